"""A labelling session: a recording's frames over the design, and the labels a person gives.

Labels file (JSON, written atomically after every change, so a crash loses nothing):
``{"format": "framewright-labels", "version": 1, "recording": "site.db3", "design": "<frame_id>",
"frames": {"<frame_number>": {"<component_id>": "installed" | "not_installed" | "unclear"}}}``.
A component left unlabelled in a frame counts as unclear (it is not scored).
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.errors import BadInputError

LABELS_FORMAT = "framewright-labels"
VALUES = ("installed", "not_installed", "unclear")


class Labels(BaseModel):
    """The labels file."""

    model_config = ConfigDict(extra="forbid")

    format: str = Field(LABELS_FORMAT, pattern=f"^{LABELS_FORMAT}$")
    version: int = Field(1, ge=1, le=1)
    recording: str = ""
    design: str = ""
    frames: dict[str, dict[str, str]] = Field(default_factory=dict)

    def check(self, design: Design, source: Path) -> None:
        """Every id is a design component and every value one of VALUES (BadInputError)."""
        known = set(design.ids())
        for number, marks in self.frames.items():
            if not number.isdigit():
                raise BadInputError(source, f"frame {number!r}: not a frame number")
            for cid, value in marks.items():
                if cid not in known:
                    raise BadInputError(source, f"frame {number}: unknown component {cid!r}")
                if value not in VALUES:
                    raise BadInputError(source, f"frame {number}, {cid}: {value!r} is not one "
                                                f"of {', '.join(VALUES)}")


def read_labels(path: Path, design: Design) -> Labels:
    """The labels file (an empty session when it does not exist yet)."""
    if not path.exists():
        return Labels(design=design.frame_id)
    try:
        labels = Labels.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(path, f"unreadable labels file: {exc}") from None
    except ValidationError as exc:
        err = exc.errors()[0]
        raise BadInputError(path, f"{'.'.join(map(str, err['loc']))}: {err['msg']}") from None
    labels.check(design, path)
    if labels.design and labels.design != design.frame_id:
        raise BadInputError(path, f"labels are for design {labels.design!r}, not {design.frame_id!r}")
    return labels


def write_labels(path: Path, labels: Labels) -> None:
    """Write atomically (temporary file, fsync, rename)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(json.dumps(labels.model_dump(), indent=1) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def recording_frames(recording: Path, every: int = 1,
                     max_frames: int | None = None) -> Iterator[tuple[int, Frame]]:
    """(frame number, frame) of a .db3 recording, every ``every``-th, played back through
    the live camera's code path (BadInputError for a missing or unreadable file)."""
    from appliance.camera.errors import CameraError, EndOfStreamError
    from appliance.camera.registry import open_camera
    from appliance.camera.settings import RecordingCamera

    if not recording.is_file():
        raise BadInputError(recording, "no such recording")
    try:
        camera = open_camera(RecordingCamera(path=recording))
        camera.open()
    except CameraError as exc:
        raise BadInputError(recording, str(exc)) from None
    count = 0
    try:
        for k in range(10**9):
            try:
                frame = camera.read(timeout_s=5.0)
            except EndOfStreamError:
                break
            except CameraError as exc:
                raise BadInputError(recording, str(exc)) from None
            if k % every:
                continue
            yield frame.index, frame
            count += 1
            if max_frames is not None and count >= max_frames:
                break
    finally:
        camera.close()


def overlay(frame: Frame, design: Design, pose: np.ndarray) -> np.ndarray:
    """The colour frame with every design footprint drawn where the camera sees its top,
    numbered by its index in the design (the list on the page uses the same numbers)."""
    import cv2

    from appliance.perception.geometry import INCH, project

    img = np.ascontiguousarray(frame.color.copy())
    K = frame.camera.K()
    for i, c in enumerate(design.components):
        pts = np.c_[np.asarray(c.geometry.corners) * INCH, np.full(4, c.geometry.z_range[1] * INCH)]
        px = np.round(project(pts, K, pose)).astype(np.int32)
        cv2.polylines(img, [px], True, (255, 40, 200), 2, cv2.LINE_AA)
        cx, cy = px.mean(axis=0).astype(int)
        cv2.putText(img, str(i), (int(cx) - 8, int(cy) + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                    (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, str(i), (int(cx) - 8, int(cy) + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return img


def frame_pose(frame: Frame, workcell: Any) -> np.ndarray:
    """The pose from the frame's own markers, else the one the recording carries."""
    from appliance.perception.calibration import CalibrationError, calibrate

    try:
        return np.asarray(calibrate(frame, workcell).T_camera_design, float)
    except (CalibrationError, ValueError):
        return frame.camera.T()


@dataclass
class LabelSession:
    """Frames (as overlaid JPEGs), the design image and the labels, behind a lock."""

    design: Design
    recording: Path
    labels_path: Path
    numbers: list[int]
    images: dict[int, bytes]
    design_png: bytes
    labels: Labels

    def __post_init__(self) -> None:
        self.lock = threading.Lock()

    @classmethod
    def load(cls, design: Design, recording: Path, labels_path: Path, workcell: Any = None,
             every: int = 1, max_frames: int | None = None) -> LabelSession:
        """Read the recording once: each frame overlaid with the footprints, as JPEG."""
        import cv2

        from appliance.design.image import render_design_image
        from appliance.workcell import load_workcell

        labels = read_labels(labels_path, design)
        workcell = workcell or load_workcell()
        images: dict[int, bytes] = {}
        pose = None
        for number, frame in recording_frames(recording, every, max_frames):
            if pose is None:  # a fixed camera: solved once, from the first frame's markers
                pose = frame_pose(frame, workcell)
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(overlay(frame, design, pose),
                                                        cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 85])
            images[number] = jpg.tobytes()
        if not images:
            raise BadInputError(recording, "the recording holds no frames")
        ok, png = cv2.imencode(".png", cv2.cvtColor(render_design_image(design), cv2.COLOR_RGB2BGR))
        labels.recording = labels.recording or recording.name
        labels.design = design.frame_id
        return cls(design, recording, labels_path, sorted(images), images, png.tobytes(), labels)

    def summary(self) -> dict[str, Any]:
        """What the page needs to start: frames, components and the labels so far."""
        with self.lock:
            return {"recording": self.recording.name, "design": self.design.frame_id,
                    "frames": self.numbers,
                    "components": [{"index": i, "component_id": c.component_id, "type": c.type}
                                   for i, c in enumerate(self.design.components)],
                    "values": list(VALUES), "labels": self.labels.frames}

    def set(self, number: int, marks: dict[str, str]) -> dict[str, str]:
        """Replace one frame's labels and save (ValueError on an unknown frame, id or value)."""
        if number not in self.images:
            raise ValueError(f"no frame {number} in this recording")
        known = set(self.design.ids())
        for cid, value in marks.items():
            if cid not in known:
                raise ValueError(f"unknown component {cid!r}")
            if value not in VALUES:
                raise ValueError(f"{cid}: {value!r} is not one of {', '.join(VALUES)}")
        with self.lock:
            self.labels.frames[str(number)] = dict(marks)
            write_labels(self.labels_path, self.labels)
            return dict(marks)
