"""Cameras chosen by name from settings and imported late (a missing SDK breaks one kind only)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from appliance.camera.base import Camera
from appliance.camera.errors import CameraUnavailableError
from appliance.loading import load_class

#: settings `type` -> (module, class); only the one asked for is imported.
CAMERAS: dict[str, tuple[str, str]] = {
    "sim": ("appliance.camera.sim", "SimulatedCamera"),
    "folder": ("appliance.camera.folder", "FolderFrameCamera"),
    "recording": ("drivers.realsense.playback", "RealSensePlaybackCamera"),
    "realsense": ("drivers.realsense.live", "RealSenseLiveCamera"),
}


def camera_class(kind: str) -> type[Camera]:
    """The Camera class for a settings `type`; CameraUnavailableError if it cannot load."""
    if kind not in CAMERAS:
        raise CameraUnavailableError(f"unknown camera type {kind!r} (known: {', '.join(CAMERAS)})")
    try:
        cls: type[Camera] = load_class(CAMERAS, kind)
    except ImportError as exc:
        raise CameraUnavailableError(
            f"camera type {kind!r} needs {exc.name or CAMERAS[kind][0]} (pip install 'framewright[realsense]')"
        ) from None
    return cls


def open_camera(
    settings: Any,
    *,
    design: Any = None,
    installed_source: Callable[[], Iterable[str]] | None = None,
    workcell: Any = None,
) -> Camera:
    """Build the camera the settings name (no I/O yet: open() or the first read() connects).

    For the sim camera, `installed_source()` returns the ids physically built so far.
    """
    cls = camera_class(settings.type)
    if settings.type == "sim":
        return cls(settings, design=design, installed_source=installed_source, workcell=workcell)  # type: ignore[call-arg]
    return cls(settings)  # type: ignore[call-arg]
