"""The workcell: calibration markers on the table, the table itself and the default camera pose.

Read from ``configs/workcell.yaml``. Perception calibrates from the marker layout; the
simulator renders the same layout, so both agree on where the design frame is.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from appliance.configfile import CONFIGS_DIR, validate_file

ARUCO_DICTIONARIES = (
    "DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_5X5_50", "DICT_5X5_100",
    "DICT_6X6_50", "DICT_6X6_100", "DICT_7X7_50", "DICT_ARUCO_ORIGINAL",
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Marker(_Strict):
    """One ArUco marker lying on the table top (z = 0), axes aligned with design x / y."""

    id: int = Field(..., ge=0, le=1023, description="ArUco marker id in the dictionary")
    center: tuple[float, float] = Field(..., description="Marker centre [x_m, y_m], design frame")


class Table(_Strict):
    """The framing table's top (z = 0) in the design frame, metres."""

    x_range: tuple[float, float] = Field((-0.40, 6.50), description="Table top x extent, m")
    y_range: tuple[float, float] = Field((-0.42, 2.89), description="Table top y extent, m")
    height_m: float = Field(0.80, ge=0.05, le=1.5, description="Table top above the floor, m")

    @field_validator("x_range", "y_range")
    @classmethod
    def _ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[1] <= v[0]:
            raise ValueError("range must be [low, high] with low < high")
        return v


class CameraPose(_Strict):
    """The overhead camera: where it hangs, how it is turned, and its intrinsics."""

    height_m: float = Field(3.8, ge=1.0, le=8.0, description="Optical centre above the table, m")
    target: tuple[float, float] = Field(
        (3.048, 1.2336), description="Design point [x_m, y_m] straight below the optical centre"
    )
    yaw_deg: float = Field(0.0, ge=-45, le=45, description="Turn about the vertical, degrees")
    tilt_deg: float = Field(0.0, ge=0, le=20, description="Optical axis off vertical, degrees")
    tilt_azimuth_deg: float = Field(0.0, ge=-360, le=360, description="Direction of the tilt")
    width: int = Field(1280, ge=64, le=4096)
    height: int = Field(720, ge=64, le=4096)
    fx: float = Field(640.0, gt=0)
    fy: float = Field(640.0, gt=0)
    cx: float = 640.0
    cy: float = 360.0
    depth_scale: float = Field(0.001, gt=0, description="Metres per depth unit")

    def T_camera_design(self) -> np.ndarray:
        """4x4 transform from design-frame metres to the OpenCV camera frame."""
        return camera_transform(self.target, self.height_m, self.yaw_deg, self.tilt_deg,
                                self.tilt_azimuth_deg)


class StockLocation(_Strict):
    """A lumber stack (or a safe drop place) beside the table: where robots pick members."""

    name: str = Field(..., min_length=1, max_length=40, description="stack name")
    center: tuple[float, float, float] = Field(
        ..., description="top of the stack [x, y, z] m, design frame (z from the table top)"
    )
    yaw_deg: float = Field(0.0, ge=-360, le=360, description="direction the members lie in")
    types: list[str] | None = Field(None, description="component types stacked here (null = all)")
    drop: bool = Field(False, description="a safe drop place only (members are put down here)")


def _default_stock() -> list[StockLocation]:
    return [StockLocation(name="south", center=(3.05, -1.0, 0.0)),
            StockLocation(name="north", center=(3.05, 3.5, 0.0))]


class Workcell(_Strict):
    """The whole workcell configuration (configs/workcell.yaml)."""

    aruco_dictionary: str = Field("DICT_4X4_50", description="cv2.aruco predefined dictionary name")
    marker_size_m: float = Field(0.15, gt=0.02, le=0.5, description="Marker side (black border), m")
    markers: list[Marker] = Field(..., min_length=1, description="Markers on the table top")
    table: Table = Field(default_factory=Table)
    camera: CameraPose = Field(default_factory=CameraPose)
    stock: list[StockLocation] = Field(
        default_factory=_default_stock, max_length=32,
        description="lumber stacks and safe drop places robots pick from / put members back on",
    )

    @field_validator("aruco_dictionary")
    @classmethod
    def _known_dictionary(cls, v: str) -> str:
        if v not in ARUCO_DICTIONARIES:
            raise ValueError(f"unknown ArUco dictionary {v!r}; one of {', '.join(ARUCO_DICTIONARIES)}")
        return v

    @model_validator(mode="after")
    def _markers_valid(self) -> Workcell:
        ids = [m.id for m in self.markers]
        if len(set(ids)) != len(ids):
            raise ValueError("marker ids must be unique")
        (x0, x1), (y0, y1) = self.table.x_range, self.table.y_range
        half = self.marker_size_m / 2
        for m in self.markers:
            cx, cy = m.center
            if not (x0 <= cx - half and cx + half <= x1 and y0 <= cy - half and cy + half <= y1):
                raise ValueError(f"marker {m.id} is not fully on the table")
        return self

    def marker_corners(self, marker_id: int) -> np.ndarray:
        """The 4 corners (4x3, metres, z = 0) in ArUco order: TL, TR, BR, BL as seen from above."""
        m = next((m for m in self.markers if m.id == marker_id), None)
        if m is None:
            raise KeyError(marker_id)
        h = self.marker_size_m / 2
        cx, cy = m.center
        # "Top" of the marker is design +y (image up in the default view).
        return np.array([[cx - h, cy + h, 0], [cx + h, cy + h, 0], [cx + h, cy - h, 0],
                         [cx - h, cy - h, 0]], dtype=float)

    def aruco_dictionary_id(self) -> int:
        """The cv2.aruco constant for the configured dictionary."""
        import cv2

        return int(getattr(cv2.aruco, self.aruco_dictionary))


def camera_transform(target: tuple[float, float], height_m: float, yaw_deg: float = 0.0,
                     tilt_deg: float = 0.0, tilt_azimuth_deg: float = 0.0) -> np.ndarray:
    """T_camera_design for a camera at (target, height) looking down, turned and tilted."""
    r0 = np.diag([1.0, -1.0, -1.0])  # camera axes in design: x = x, y = -y, z = -z
    yaw = math.radians(yaw_deg)
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    az = math.radians(tilt_azimuth_deg)
    axis = np.array([math.cos(az), math.sin(az), 0.0])
    rt = _rotation(axis, math.radians(tilt_deg))
    r_design_camera = rt @ rz @ r0.T  # columns: camera axes expressed in design
    r_cd = r_design_camera.T
    centre = np.array([target[0], target[1], height_m])
    out = np.eye(4)
    out[:3, :3] = r_cd
    out[:3, 3] = -r_cd @ centre
    return out


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix about a unit axis."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def load_workcell(path: str | Path | None = None) -> Workcell:
    """Load configs/workcell.yaml (or ``path``); errors name file, line and key."""
    p = Path(path) if path is not None else CONFIGS_DIR / "workcell.yaml"
    try:
        stamp = p.stat().st_mtime_ns
    except OSError:
        stamp = -1
    return _load_cached(str(p.resolve()), stamp).model_copy(deep=True)


@lru_cache(maxsize=8)
def _load_cached(path: str, stamp: int) -> Workcell:
    """Parse once per file version (renderers load the workcell for every frame)."""
    return validate_file(Workcell, Path(path))
