"""What to render: setting, clutter, people, light, camera pose and the seed (SceneSpec)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from appliance.design.tolerance import PlacementTolerance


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


class MemberPlacement(_Strict):
    """How one member lies, relative to its design footprint (a test's override)."""

    offset_in: tuple[float, float] = Field((0.0, 0.0), description="Centre shift (design x, y), in")
    angle_deg: float = Field(0.0, ge=-45, le=45, description="Turn about its centre, degrees")
    width_scale: float = Field(1.0, ge=0.8, le=1.2, description="Lumber width / nominal width")
    bow_in: float = Field(0.0, ge=-2, le=2, description="Sideways bow at mid-length, in")


class PlacementSpec(_Strict):
    """Members as a crew places them before nailing (error drawn from the seed) and overrides."""

    crew: bool = Field(False, description="Draw crew placement error; False = exactly on footprints")
    max_offset_in: float = Field(0.6, ge=0, le=6, description="Largest centre shift of a board "
                                 "laid with care, in (normal, sigma half this)")
    max_angle_deg: float = Field(1.5, ge=0, le=15, description="Largest turn of a board laid "
                                 "with care, degrees")
    max_end_shift_in: float = Field(
        0.8, ge=0, le=12, description="Largest sideways shift of a member's end from the turn, in "
        "(a long board lies along the boards it abuts)")
    slip_share: float = Field(
        0.06, ge=0, le=1, description="Share of board groups laid with a slip: an error drawn "
        "uniformly over the whole range below (so tolerances and false rates are measured "
        "across it, not across a gap)")
    slip_offset_in: float = Field(3.0, ge=0, le=6, description="Largest slip shift, in")
    slip_angle_deg: float = Field(10.0, ge=0, le=15, description="Largest slip turn, degrees")
    slip_end_shift_in: float = Field(
        3.0, ge=0, le=12, description="Largest end shift a slip turn gives a long board, in")
    tolerance: PlacementTolerance = Field(
        default_factory=PlacementTolerance, description="Truth: the tolerance a board is judged "
        "misplaced by (the product's default perception.placement)")
    width_tolerance: float = Field(0.02, ge=0, le=0.1, description="Largest relative width error")
    max_bow_in: float = Field(0.25, ge=0, le=1.5, description="Largest bow of a long vertical, in")
    overrides: dict[str, MemberPlacement] = Field(
        default_factory=dict, description="component_id -> exact placement (replaces the draw)")


class PoseError(_Strict):
    """A pose error: the reported pose is the true one moved by this (camera frame)."""

    shift_m: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="Camera shift, m")
    rotation_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="Rotation vector of the camera, degrees")


class MarkerCover(_Strict):
    """Something lying over a calibration marker (a rag, an offcut, a glove)."""

    marker_id: int = Field(..., ge=0, le=1023)
    share: float = Field(0.6, gt=0, le=1.5, description="Covered share of the marker side")
    kind: Literal["rag", "board", "glove"] = "rag"


class Visitor(_Strict):
    """A crew member at a given place: beyond one long edge of the table, hands reaching in."""

    at_in: tuple[float, float] = Field(..., description="Where their hands reach, design inches")
    side: Literal["south", "north"] = Field(
        "south", description="Table edge they stand at (south = the low-y edge)")
    hands_m: float = Field(0.22, ge=0.1, le=0.8, description="Hands above the table top, m")


class SceneSpec(_Strict):
    """One synthetic scene: the render is a pure function of the design, installed set and this."""

    setting: Literal["indoor", "outdoor"] = "indoor"
    clutter: bool = Field(False, description="Tools, offcuts, lumber stack, cables, cobots")
    people: int = Field(0, ge=0, le=4, description="Crew members in view")
    visitors: list[Visitor] = Field(
        default_factory=list, max_length=4,
        description="Crew members at given places (a timeline's or a test's), besides `people`")
    light: LightSpec = Field(default_factory=LightSpec)
    camera: CameraSpec = Field(default_factory=CameraSpec)
    table: Literal["plywood", "steel", "tarp"] | None = Field(
        None, description="Table top; None = plywood or steel indoors, tarp outdoors"
    )
    tarp_color: tuple[float, float, float] | None = Field(None, description="Outdoor tarp RGB 0..1")
    lumber_tone: float | None = Field(None, ge=-1, le=1, description="-1 pale .. 1 dark/red lumber")
    sensor_effects: bool = Field(True, description="Noise, blur, JPEG, depth holes; off = ideal")
    depth_subpixel_px: float | None = Field(
        None, gt=0, le=0.5, description="Stereo subpixel error, px (depth noise); None = the "
        "setting's camera (0.08 px, D435 indoors / D455 outdoors)")
    placement: PlacementSpec = Field(default_factory=PlacementSpec)
    reported_pose: Literal["true", "nominal", "error"] = Field(
        "true", description="Pose the frame carries: the true one (an oracle, for unit tests), "
        "the workcell's nominal one, or the true one moved by pose_error (stale or bumped)")
    pose_error: PoseError = Field(default_factory=PoseError)
    covers: list[MarkerCover] = Field(default_factory=list, description="Markers covered")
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
