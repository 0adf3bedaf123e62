"""What to render: setting, clutter, people, light, camera pose and the seed (SceneSpec)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CameraSpec(_Strict):
    """Camera pose relative to the frame centre (design frame, metres / degrees)."""

    height_m: float = Field(3.8, ge=1.5, le=6.0, description="Optical centre above the table top")
    offset: tuple[float, float] = Field((0.0, 0.0), description="Shift from the frame centre, m")
    yaw_deg: float = Field(0.0, ge=-30, le=30, description="Turn about the vertical")
    tilt_deg: float = Field(0.0, ge=0, le=15, description="Optical axis off vertical")
    tilt_azimuth_deg: float = Field(0.0, ge=-360, le=360, description="Direction of the tilt")


class LightSpec(_Strict):
    """Lighting and exposure; every field left out is drawn from the seed."""

    exposure: float | None = Field(None, ge=0.3, le=3.0, description="Overall gain (auto-exposure)")
    sun_azimuth_deg: float | None = Field(None, ge=-360, le=360, description="Outdoor sun direction")
    sun_elevation_deg: float | None = Field(None, ge=10, le=90, description="Outdoor sun height")
    cloud: float | None = Field(None, ge=0, le=1, description="Cloud cover 0 (clear) .. 1 (overcast)")
    white_balance: tuple[float, float, float] | None = Field(None, description="RGB gains")
    lamps: int | None = Field(None, ge=1, le=6, description="Indoor ceiling lamps")


class SceneSpec(_Strict):
    """One synthetic scene: the render is a pure function of the design, installed set and this."""

    setting: Literal["indoor", "outdoor"] = "indoor"
    clutter: bool = Field(False, description="Tools, offcuts, lumber stack, cables, cobots")
    people: int = Field(0, ge=0, le=4, description="Crew members in view")
    light: LightSpec = Field(default_factory=LightSpec)
    camera: CameraSpec = Field(default_factory=CameraSpec)
    table: Literal["plywood", "steel", "tarp"] | None = Field(
        None, description="Table top; None = plywood or steel indoors, tarp outdoors"
    )
    tarp_color: tuple[float, float, float] | None = Field(None, description="Outdoor tarp RGB 0..1")
    lumber_tone: float | None = Field(None, ge=-1, le=1, description="-1 pale .. 1 dark/red lumber")
    sensor_effects: bool = Field(True, description="Noise, blur, JPEG, depth holes; off = ideal")
    seed: int = Field(0, ge=0)


def random_scene(seed: int, setting: str = "indoor", clutter: bool = False, people: int = 0,
                 vary_camera: bool = True) -> SceneSpec:
    """A scene with the camera pose, light and style varied within realistic ranges."""
    rng = np.random.default_rng([seed, 7])
    cam = CameraSpec()
    if vary_camera:
        cam = CameraSpec(
            height_m=float(rng.uniform(3.6, 4.0)),
            offset=(float(rng.normal(0, 0.12)), float(rng.normal(0, 0.08))),
            yaw_deg=float(rng.normal(0, 2.0)),
            tilt_deg=float(abs(rng.normal(0, 2.5))),
            tilt_azimuth_deg=float(rng.uniform(-180, 180)),
        )
    return SceneSpec(setting=setting, clutter=clutter, people=people, camera=cam,  # type: ignore[arg-type]
                     seed=seed)
