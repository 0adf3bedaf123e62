"""Camera settings: one discriminated union per camera kind."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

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


class SimVisit(_Cam):
    """A crew member who comes to the simulated table at one frame and leaves at a later one."""

    arrive: int = Field(..., ge=0, le=10**9, description="first frame (0-based) they are in; "
                        "after the first frames, which perception learns as the scene")
    leave: int = Field(..., ge=1, le=10**9, description="first frame they are gone again")
    at_in: tuple[float, float] = Field(..., description="where their hands reach, design inches")
    side: Literal["south", "north"] = Field("south", description="table edge they stand at")

    @model_validator(mode="after")
    def _leaves_after_arriving(self) -> SimVisit:
        if self.leave <= self.arrive:
            raise ValueError(f"leave ({self.leave}) must come after arrive ({self.arrive})")
        return self


class SimCamera(_Cam):
    """The synthetic workcell renders what has been built so far."""

    type: Literal["sim"] = "sim"
    setting: Literal["indoor", "outdoor"] = "indoor"
    clutter: bool = False
    people: bool = False
    seed: int = Field(0, ge=0)
    placement: Literal["crew", "exact"] = Field(
        "crew", description="boards laid as a crew lays them (small errors, now and then a "
        "slip past the tolerance), or exactly on their footprints")
    visits: list[SimVisit] = Field(
        default_factory=list, max_length=100,
        description="a timeline of crew members coming to the table and leaving (by frame)")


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
