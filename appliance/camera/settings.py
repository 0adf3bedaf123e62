"""Camera settings: one discriminated union per camera kind."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field


class _Cam(BaseModel):
    model_config = ConfigDict(extra="forbid")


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


class RealSenseCamera(_Cam):
    """A live RealSense device."""

    type: Literal["realsense"] = "realsense"
    serial: str | None = None
    width: int = Field(1280, ge=320, le=1920)
    height: int = Field(720, ge=240, le=1080)
    fps: int = Field(15, ge=1, le=90)
    filters: list[Literal["decimation", "spatial", "temporal", "hole_filling"]] = Field(
        default_factory=lambda: ["spatial", "temporal"]
    )


CameraSettings = Annotated[
    Union[SimCamera, FolderCamera, RecordingCamera, RealSenseCamera], Field(discriminator="type")
]


def default_camera() -> SimCamera:
    """The embedded default: the synthetic workcell."""
    return SimCamera()
