"""A folder of frame folders (contracts.md) played as a camera, in name order."""

from __future__ import annotations

from pathlib import Path

from appliance.camera.base import Camera
from appliance.camera.errors import CameraUnavailableError, CorruptRecordingError, EndOfStreamError
from appliance.camera.frame import Frame, read_frame_dir
from appliance.camera.settings import FolderCamera
from appliance.errors import BadInputError

NOMINAL_FPS = 30.0


def frame_dirs(path: str | Path) -> list[Path]:
    """The frame folders under `path` (itself, if it is one), sorted by name."""
    path = Path(path)
    if (path / "camera.json").is_file():
        return [path]
    if not path.is_dir():
        return []
    return sorted(p for p in path.iterdir() if (p / "camera.json").is_file())


class FolderFrameCamera(Camera):
    """Reads frame folders one per read(); `loop` starts again after the last one."""

    def __init__(self, settings: FolderCamera) -> None:
        super().__init__()
        self.settings = settings
        self.path = Path(settings.path)
        self.name = f"folder {self.path.name}"
        self._dirs: list[Path] = []
        self._next = 0

    def _open(self, timeout_s: float) -> None:
        if not self.path.is_dir():
            raise CameraUnavailableError("not a folder", source=self.name)
        self._dirs = frame_dirs(self.path)
        if not self._dirs:
            raise CameraUnavailableError(
                "holds no frame folders (color.png, depth.png, camera.json)",
                source=self.name,
            )
        self._next = 0

    def _read(self, timeout_s: float) -> Frame:
        count = len(self._dirs)
        if self._next >= count and not self.settings.loop:
            raise EndOfStreamError(f"all {count} frames of {self.path} were read", source=self.name)
        index = self._next
        folder = self._dirs[index % count]
        try:
            frame = read_frame_dir(folder)
        except BadInputError as exc:
            raise CorruptRecordingError(exc.source or folder, exc.problem) from None
        self._next += 1
        frame.index = index
        frame.timestamp = index / NOMINAL_FPS
        frame.meta.update(path=str(folder), frame_number=index)
        return frame

    def _close(self) -> None:
        self._dirs = []
