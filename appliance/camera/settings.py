"""Camera settings: one discriminated union per camera kind."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

DepthFilter = Literal["decimation", "spatial", "temporal", "hole_filling"]


def _default_filters() -> list[DepthFilter]:
    """The librealsense post-processing filters on by default."""
    return ["spatial", "temporal"]


class _Cam(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RetrySettings(_Cam):
    """Exponential back-off between attempts to (re)connect a live device."""

    attempts: int = Field(5, ge=1, le=1000, description="Connection attempts per open() call")
    initial_delay_s: float = Field(0.5, ge=0.0, le=60.0, description="Wait after the first failure")
    factor: float = Field(2.0, ge=1.0, le=10.0, description="Each wait is this many times the last")
    max_delay_s: float = Field(10.0, ge=0.0, le=600.0, description="Longest wait between attempts")


class SimCamera(_Cam):
    """The synthetic workcell renders what has been built so far."""

    type: Literal["sim"] = "sim"
    setting: Literal["indoor", "outdoor"] = "indoor"
    clutter: bool = False
    people: bool = False
    seed: int = Field(0, ge=0)


class FolderCamera(_Cam):
    """A folder of frame folders (contracts.md), played in name order."""

    type: Literal["folder"] = "folder"
    path: Path
    loop: bool = False


class RecordingCamera(_Cam):
    """A librealsense recording (.db3 / .bag) played back through the live code path."""

    type: Literal["recording"] = "recording"
    path: Path
    loop: bool = False
    real_time: bool = Field(
        False, description="Pace playback at the recorded rate (false: as fast as it is read)"
    )
    camera_json: Path | None = Field(
        None, description="camera.json whose T_camera_design applies when the recording has no sidecar"
    )


class RealSenseCamera(_Cam):
    """A live RealSense device."""

    type: Literal["realsense"] = "realsense"
    serial: str | None = None
    width: int = Field(1280, ge=320, le=1920)
    height: int = Field(720, ge=240, le=1080)
    fps: int = Field(15, ge=1, le=90)
    filters: list[DepthFilter] = Field(default_factory=_default_filters)
    align: bool = Field(True, description="Align depth to colour with librealsense's rs.align")
    camera_json: Path | None = Field(
        None, description="camera.json holding the calibrated T_camera_design for this mounting"
    )
    open_timeout_s: float = Field(10.0, gt=0, le=300, description="Time allowed for open()")
    retry: RetrySettings = Field(default_factory=RetrySettings)


CameraSettings = Annotated[
    SimCamera | FolderCamera | RecordingCamera | RealSenseCamera, Field(discriminator="type")
]


def default_camera() -> SimCamera:
    """The embedded default: the synthetic workcell."""
    return SimCamera()
