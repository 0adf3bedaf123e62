"""Freed frame buffers go back to the system after a cycle."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from appliance.service.memory import trim


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_trim_returns_freed_frame_buffers() -> None:
    large = np.ones(16 << 20, np.uint8)
    del large  # one large free: glibc raises its mmap threshold
    base = _rss_mb()
    big, pins = [], []
    for _ in range(100):  # 100 x 1 MB on the heap, each pinned by a small block after it
        big.append(np.ones(1 << 20, np.uint8))
        pins.append(np.ones(8192, np.uint8))
    before = _rss_mb()
    big.clear()
    kept = _rss_mb()
    assert trim()
    after = _rss_mb()
    assert before - base > 90, (base, before)
    assert kept - after > 20 and after - base < 15, (base, before, kept, after)
    assert len(pins) == 100
