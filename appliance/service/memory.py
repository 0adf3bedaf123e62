"""Give freed frame buffers back to the system after each cycle (glibc keeps them otherwise).

Each cycle allocates and frees a few hundred MB of short-lived image arrays. glibc raises its
mmap threshold after the first large free, so later arrays come from the heap and the freed
pages stay in the process: the resident set grows by ~100 MB that nothing uses. `malloc_trim`
returns them (about 3 ms per call at 1280x720). Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Callable

_trim: Callable[[int], int] | None = None
_looked = False


def trim() -> bool:
    """Return freed heap pages to the system; False where the C library cannot."""
    global _trim, _looked
    if not _looked:
        _looked = True
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            _trim = libc.malloc_trim
        except (OSError, AttributeError):
            _trim = None
    if _trim is None:
        return False
    _trim(0)
    return True
