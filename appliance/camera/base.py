"""The one camera interface of the core (py_trees-like contract) and its health report.

Construction does no I/O; `open()` connects (with a timeout); `read(timeout_s)` returns the
next *new* frame or raises a typed :mod:`appliance.camera.errors` error; `close()` releases.
A camera that is down raises (and `health()` says down); a scene that does not change still
yields frames with increasing `frame.index` and fresh `frame.meta["received_at"]`.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from types import TracebackType
from typing import Literal

from appliance.camera.errors import CameraError
from appliance.camera.frame import Frame

HealthStatus = Literal["ok", "down", "closed"]


@dataclass(frozen=True)
class CameraHealth:
    """What the status page shows: ok / down (with the reason) / closed, and the last frame."""

    status: HealthStatus
    reason: str = ""
    frames_read: int = 0
    last_frame_index: int | None = None
    last_frame_age_s: float | None = None

    @property
    def ok(self) -> bool:
        """True when the camera is streaming."""
        return self.status == "ok"

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready form."""
        return {
            "status": self.status,
            "reason": self.reason,
            "frames_read": self.frames_read,
            "last_frame_index": self.last_frame_index,
            "last_frame_age_s": self.last_frame_age_s,
        }


class Camera(ABC):
    """An RGB-D source producing :class:`Frame` objects (colour, aligned depth, camera info)."""

    name: str = "camera"

    def __init__(self) -> None:
        self._is_open = False
        self._down_reason = ""
        self._frames_read = 0
        self._last_index: int | None = None
        self._last_at: float | None = None

    # -- the contract -------------------------------------------------------------------
    def open(self, timeout_s: float = 10.0) -> None:
        """Connect to the source; raises CameraUnavailableError (or CorruptRecordingError)."""
        if self._is_open:
            return
        try:
            self._open(timeout_s)
        except CameraError as exc:
            self._down_reason = exc.reason
            raise
        self._is_open = True
        self._down_reason = ""

    def read(self, timeout_s: float = 2.0) -> Frame:
        """The next new frame; raises a CameraError subclass when none can be had.

        A camera that was never opened (or was closed) is opened first within `timeout_s`.
        """
        if not self._is_open:
            self.open(timeout_s)
        try:
            frame = self._read(timeout_s)
        except CameraError as exc:
            self._down_reason = exc.reason
            raise
        self._down_reason = ""
        self._frames_read += 1
        self._last_index = frame.index
        self._last_at = time.monotonic()
        frame.meta.setdefault("source", self.name)
        frame.meta["received_at"] = time.time()
        return frame

    def close(self) -> None:
        """Release the source; safe to call twice."""
        if self._is_open:
            self._is_open = False
            self._close()

    def health(self) -> CameraHealth:
        """ok while frames come; down with the last error's reason; closed before open()."""
        age = None if self._last_at is None else round(time.monotonic() - self._last_at, 3)
        if not self._is_open:
            status: HealthStatus = "down" if self._down_reason else "closed"
        else:
            status = "down" if self._down_reason else "ok"
        return CameraHealth(status, self._down_reason, self._frames_read, self._last_index, age)

    # -- for implementations ------------------------------------------------------------
    @abstractmethod
    def _open(self, timeout_s: float) -> None:
        """Connect; raise a CameraError on failure."""

    @abstractmethod
    def _read(self, timeout_s: float) -> Frame:
        """Return the next new frame or raise a CameraError."""

    @abstractmethod
    def _close(self) -> None:
        """Release resources."""

    # -- context manager ----------------------------------------------------------------
    def __enter__(self) -> Camera:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def is_new_frame(previous: Frame | None, frame: Frame) -> bool:
    """True when `frame` is a different capture than `previous` (index or timestamp moved)."""
    if previous is None:
        return True
    return (frame.index, frame.timestamp) != (previous.index, previous.timestamp)
