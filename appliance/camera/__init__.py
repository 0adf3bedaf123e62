"""Camera subsystem: one interface (`Camera`), cameras opened by name (`open_camera`)."""

from __future__ import annotations

from typing import Any


def open_camera(settings: Any, **kwargs: Any) -> Any:
    """See :func:`appliance.camera.registry.open_camera` (imported late to keep this light)."""
    from appliance.camera.registry import open_camera as _open_camera

    return _open_camera(settings, **kwargs)
