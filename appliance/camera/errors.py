"""Camera errors: one root, split by what the caller does about them."""

from __future__ import annotations

from pathlib import Path

from appliance.errors import BadInputError, FramewrightError


class CameraError(FramewrightError):
    """Root of every camera fault; `reason` is a short human sentence."""

    def __init__(self, reason: str, *, source: str | None = None) -> None:
        self.reason = reason
        self.source = source
        super().__init__(f"camera {source}: {reason}" if source else f"camera: {reason}")


class CameraUnavailableError(CameraError):
    """The camera could not be opened (no device, wrong serial, missing folder)."""


class CameraDisconnectedError(CameraError):
    """The device was connected and went away while streaming (unplugged, reset)."""


class CameraTimeoutError(CameraError, TimeoutError):
    """No new frame arrived within the read timeout although the device is present."""


class EndOfStreamError(CameraError):
    """A recording or frame folder has no more frames (and is not set to loop)."""


class CorruptRecordingError(CameraError, BadInputError):
    """A recording or frame folder is unreadable; one line naming the file."""

    def __init__(self, path: str | Path, problem: str) -> None:
        BadInputError.__init__(self, path, problem)
        self.reason = " ".join(problem.split())

    def __str__(self) -> str:
        return self.one_line()
