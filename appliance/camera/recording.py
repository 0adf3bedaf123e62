"""Recording helpers that need no SDK: the `FILE.db3.json` sidecar and frame sequencing.

A RealSense recording holds colour, depth, intrinsics and depth units but not where the
camera hangs over the table. The sidecar beside it keeps `T_camera_design` (design metres
-> camera metres, as in camera.json) and each frame's `truth` when the frames had one.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.camera.errors import CorruptRecordingError
from appliance.camera.frame import Frame

SIDECAR_FORMAT = "framewright-recording"


class SidecarFrame(BaseModel):
    """One recorded frame's number, timestamp and optional truth."""

    model_config = ConfigDict(extra="allow")

    frame_number: int
    timestamp_ms: float
    truth: dict[str, Any] | None = None


class Sidecar(BaseModel):
    """What a recording's sidecar stores beside the .db3."""

    model_config = ConfigDict(extra="allow")

    format: str = SIDECAR_FORMAT
    version: int = 1
    T_camera_design: list[list[float]] = Field(..., min_length=4, max_length=4)
    fps: int = Field(30, ge=1)
    source: str = ""
    frames: list[SidecarFrame] = Field(default_factory=list)

    def truth_for(self, frame_number: int) -> dict[str, Any] | None:
        """The truth recorded for a frame number (None when there is none)."""
        for item in self.frames:
            if item.frame_number == frame_number:
                return item.truth
        return None


def sidecar_path(recording: str | Path) -> Path:
    """FILE.db3 -> FILE.db3.json."""
    recording = Path(recording)
    return recording.with_name(recording.name + ".json")


def write_sidecar(recording: str | Path, sidecar: Sidecar) -> Path:
    """Write the sidecar next to the recording."""
    path = sidecar_path(recording)
    path.write_text(json.dumps(sidecar.model_dump(), indent=1) + "\n", encoding="utf-8")
    return path


def read_sidecar(recording: str | Path) -> Sidecar | None:
    """The recording's sidecar, None when absent; CorruptRecordingError when unreadable."""
    path = sidecar_path(recording)
    if not path.is_file():
        return None
    try:
        return Sidecar.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorruptRecordingError(path, f"unreadable sidecar: {exc}") from None
    except ValidationError as exc:
        err = exc.errors()[0]
        raise CorruptRecordingError(path, f"{'.'.join(map(str, err['loc']))}: {err['msg']}") from None


def sequence(frames: Iterable[Frame], fps: int) -> Iterator[tuple[Frame, int, float]]:
    """Frames with strictly increasing frame numbers and timestamps (ms) for a recording.

    A frame's own index / timestamp is kept when it moves forward; otherwise the next number
    and a timestamp one frame period later are used (folders of stills have neither).
    """
    number, stamp = -1, -1.0
    period_ms = 1000.0 / fps
    for frame in frames:
        number = frame.index if frame.index > number else number + 1
        own_ms = frame.timestamp * 1000.0
        stamp = own_ms if own_ms > stamp else stamp + period_ms
        yield frame, number, stamp


def read_camera_pose(camera_json: str | Path) -> list[list[float]]:
    """T_camera_design from a camera.json (contracts.md); BadInputError naming the file."""
    from appliance.camera.frame import CameraInfo
    from appliance.errors import BadInputError

    path = Path(camera_json)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict) or "T_camera_design" not in data:
            raise BadInputError(path, "has no T_camera_design")
        return CameraInfo.model_validate(data).T_camera_design
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(path, f"unreadable camera file: {exc}") from None
    except ValidationError as exc:
        err = exc.errors()[0]
        raise BadInputError(path, f"{'.'.join(map(str, err['loc']))}: {err['msg']}") from None
