"""A captured RGB-D frame and its folder form (contracts.md: color.png, depth.png, camera.json)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.errors import BadInputError


def _default_transform() -> list[list[float]]:
    """A camera 3.8 m straight above the design origin, looking down."""
    return [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 3.8], [0, 0, 0, 1]]


class CameraInfo(BaseModel):
    """Pinhole intrinsics, depth scale and the design-to-camera transform (metres)."""

    model_config = ConfigDict(extra="allow")

    width: int = Field(1280, gt=0)
    height: int = Field(720, gt=0)
    fx: float = Field(640.0, gt=0)
    fy: float = Field(640.0, gt=0)
    cx: float = 640.0
    cy: float = 360.0
    depth_scale: float = Field(0.001, gt=0)
    T_camera_design: list[list[float]] = Field(default_factory=_default_transform)

    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=float)

    def T(self) -> np.ndarray:
        """T_camera_design as a 4x4 array."""
        return np.asarray(self.T_camera_design, dtype=float)


@dataclass
class Frame:
    """One observation O_t: RGB (H x W x 3, uint8), aligned depth (H x W, uint16), camera."""

    color: np.ndarray
    depth: np.ndarray
    camera: CameraInfo
    truth: dict[str, Any] | None = None
    timestamp: float = 0.0
    index: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    def depth_m(self) -> np.ndarray:
        """Depth in metres as float32 (0 where there is no data)."""
        return self.depth.astype(np.float32) * np.float32(self.camera.depth_scale)


def read_frame_dir(path: str | Path) -> Frame:
    """Read a frame folder; any missing or invalid part is a one-line BadInputError."""
    import cv2

    path = Path(path)
    if not path.is_dir():
        raise BadInputError(path, "not a frame folder (expected color.png, depth.png, camera.json)")
    cam_path = path / "camera.json"
    try:
        camera = CameraInfo.model_validate(json.loads(cam_path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        raise BadInputError(cam_path, "missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(cam_path, f"unreadable camera file: {exc}") from None
    except ValidationError as exc:
        err = exc.errors()[0]
        raise BadInputError(cam_path, f"{'.'.join(map(str, err['loc']))}: {err['msg']}") from None
    color_path, depth_path = path / "color.png", path / "depth.png"
    for p in (color_path, depth_path):
        if not p.is_file():
            raise BadInputError(p, "missing")
    bgr = cv2.imread(str(color_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise BadInputError(color_path, "not a readable PNG image")
    depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.ndim != 2 or depth.dtype != np.uint16:
        raise BadInputError(depth_path, "not a 16-bit single-channel PNG")
    if bgr.shape[:2] != depth.shape or depth.shape != (camera.height, camera.width):
        raise BadInputError(
            path, f"colour {bgr.shape[1]}x{bgr.shape[0]}, depth {depth.shape[1]}x{depth.shape[0]}"
            f" and camera.json {camera.width}x{camera.height} disagree",
        )
    truth = None
    truth_path = path / "truth.json"
    if truth_path.is_file():
        try:
            truth = json.loads(truth_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise BadInputError(truth_path, f"invalid JSON: {exc}") from None
    return Frame(color=bgr[:, :, ::-1].copy(), depth=depth, camera=camera, truth=truth)


def write_frame_dir(frame: Frame, path: str | Path) -> Path:
    """Write a frame folder exactly as contracts.md describes."""
    import cv2

    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path / "color.png"), np.ascontiguousarray(frame.color[:, :, ::-1]))
    cv2.imwrite(str(path / "depth.png"), frame.depth.astype(np.uint16))
    (path / "camera.json").write_text(json.dumps(frame.camera.model_dump(), indent=1) + "\n")
    if frame.truth is not None:
        (path / "truth.json").write_text(json.dumps(frame.truth, indent=1) + "\n")
    return path
