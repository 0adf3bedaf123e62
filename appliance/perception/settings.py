"""Perception tuning (segmentation weights per profile, refinement tolerances)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from appliance.design.tolerance import PlacementTolerance


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ProfileWeights(_S):
    """Weights of the 6-D segmentation feature [L, a, b, wx*x, wy*y, wz*z] for one setting."""

    wx: float = Field(10.0, ge=0, le=200, description="weight of the normalised image x")
    wy: float = Field(10.0, ge=0, le=200, description="weight of the normalised image y")
    wz: float = Field(40.0, ge=0, le=400, description="weight of the normalised height above table")
    color_weight: float = Field(1.0, ge=0, le=10, description="weight of Lab in the features")
    score_color: float = Field(0.3, ge=0, le=1, description="cluster score: lumber-colour share")
    score_depth: float = Field(0.5, ge=0, le=1, description="cluster score: member-height share")
    score_position: float = Field(0.2, ge=0, le=1, description="cluster score: in-footprint share")
    mask_inconsistent_depth: bool = Field(
        False, description="drop pixels whose depth is missing or off every member height"
    )
    depth_consistency_in: float | None = Field(
        None, gt=0, le=12, description="product pipeline: drop depth this far off its 5x5 median")
    depth_min_support: float = Field(
        0.0, ge=0, le=1, description="product pipeline: valid-depth share a 5x5 window needs")


# Fitted by tests/bench/fit_profile.py (see docs/perception.md, "Auto profile").
_AUTO_CUES = ("band", "drop_m", "ground_share", "ground_match", "shadow_blue", "noise", "glare")
_AUTO_MEAN = (0.017891, 0.562827, 0.29685, 25.6815, 0.022359, 0.681519, 0.112099)
_AUTO_SCALE = (0.006075, 0.241679, 0.039822, 21.520604, 0.141197, 0.052168, 0.176343)
_AUTO_WEIGHTS = (1.6705, -1.9886, -0.2726, -0.8468, 0.3099, -0.4866, -0.0959)
_AUTO_BIAS = 0.0711


def _indoor() -> ProfileWeights:
    return ProfileWeights()


def _outdoor() -> ProfileWeights:
    return ProfileWeights(wz=80.0, color_weight=0.6, score_color=0.15, score_depth=0.65,
                          score_position=0.2, mask_inconsistent_depth=True,
                          depth_consistency_in=2.0, depth_min_support=0.5)


class AutoProfileSettings(_S):
    """`profile="auto"`: logistic regression P(outdoor) over standardised frame cues.

    Fitted by tests/bench/fit_profile.py (training seeds) and scored on held-out seeds.
    """

    cues: list[str] = Field(default_factory=lambda: list(_AUTO_CUES), description="cue names")
    mean: list[float] = Field(default_factory=lambda: list(_AUTO_MEAN), description="cue means")
    scale: list[float] = Field(default_factory=lambda: list(_AUTO_SCALE), description="cue stds")
    weights: list[float] = Field(default_factory=lambda: list(_AUTO_WEIGHTS),
                                 description="logistic weights of the standardised cues")
    bias: float = Field(_AUTO_BIAS, ge=-50, le=50, description="logistic bias")
    margin: float = Field(0.3, ge=0, lt=0.5, description="|P - 0.5| below this: unsure")
    unsure: str = Field("outdoor", pattern="^(indoor|outdoor)$",
                        description="profile used when unsure (the safer one: masking "
                                    "inconsistent depth only turns doubtful depth into no depth)")


class PlacementSettings(PlacementTolerance):
    """The site's placement tolerance (:class:`appliance.design.tolerance.PlacementTolerance`)
    and how far the registration looks for a board (docs/perception.md, "Placement
    tolerance")."""

    search_shift_in: float = Field(
        5.0, ge=1.0, le=8.0, description="how far off its mark a board is looked for, in")
    search_turn_deg: float = Field(
        11.0, ge=2.0, le=20.0, description="how far turned a board is looked for, degrees")


class CalibrationSettings(_S):
    """Limits for accepting a marker calibration."""

    min_markers: int = Field(
        2, ge=1, le=50, description="fewest markers a calibration may use (with the table depth)")
    max_error_px: float = Field(2.0, gt=0, le=50, description="largest RMS reprojection error, px")
    max_error_in: float = Field(0.25, gt=0, le=10, description="largest error bound on the table, in")
    degraded_error_in: float = Field(
        0.5, gt=0, le=10, description="per-frame pose: a bound up to this is still used (few "
        "markers visible), the state flagged unreliable; above it the calibration is refused")
    moved_px: float = Field(3.0, gt=0, le=100, description="marker shift that means 'moved', px")
    use_depth: bool = Field(True, description="fit the table plane from depth to pin tilt/height")
    min_markers_without_depth: int = Field(
        4, ge=2, le=50, description="fewest markers when the table depth cannot be fitted")
    plane_band_m: float = Field(0.15, gt=0.005, le=0.5, description="first plane-fit band about z=0, m")
    tilt_floor_mrad: float = Field(
        0.3, ge=0, le=20, description="plane tilt std floor (table flatness, depth distortion), mrad")
    depth_scale_error: float = Field(0.01, ge=0, le=0.2, description="relative depth scale error")
    corner_floor_px: float = Field(0.15, gt=0, le=5, description="smallest corner noise assumed, px")
    error_factor: float = Field(
        2.0, ge=1, le=10, description="error_in = this x the expected RMS table error (a bound)")
    systematic_in: float = Field(
        0.05, ge=0, le=1, description="unmodelled error (marker placement, corner bias), in")
    max_plane_sigmas: float = Field(
        5.0, gt=0, le=100, description="largest marker/plane disagreement, in plane sigmas")


class PerceptionSettings(_S):
    """Perception tuning (segmentation weights per profile, refinement tolerances)."""

    px_per_inch: float = Field(4.0, ge=1.0, le=10.0, description="design-plane raster resolution")
    margin_in: float = Field(12.0, ge=0, le=120, description="table region beyond the design extent")
    clusters: int = Field(6, ge=2, le=16, description="K of the K-means segmentation")
    kmeans_samples: int = Field(6000, ge=500, le=2_000_000, description="pixels K-means is fit on")
    reuse_clusters: bool = Field(True, description="start K-means from the previous frame's centres")
    fast: bool = Field(True, description="table-region raster + subsampled K-means (False: paper)")
    indoor: ProfileWeights = Field(default_factory=_indoor)
    outdoor: ProfileWeights = Field(default_factory=_outdoor)
    height_tol_in: float = Field(1.6, gt=0, le=6, description="|height - member top| counted 'at top'")
    table_tol_in: float = Field(1.0, gt=0, le=6, description="height below this is 'at table'")
    occluder_margin_in: float = Field(2.5, gt=0, le=24, description="above top by this: occluded")
    min_member_in: float = Field(6.0, gt=0, le=120, description="shortest rectangle kept, inches")
    width_tol_in: float = Field(1.0, gt=0, le=12, description="width slack vs. design members")
    merge_gap_in: float = Field(8.0, ge=0, le=48, description="largest gap bridged between fragments")
    paper_strip_in: float = Field(
        8.0, gt=0, le=48, description="paper pipeline: line opening along member axes, inches")
    paper_below_in: float = Field(
        0.7, gt=0, le=6, description="paper pipeline: tolerance below a member top of the "
        "height averaged along the member, in")
    paper_min_share: float = Field(
        0.5, gt=0, le=1, description="paper pipeline: shortest strip kept, share of the "
        "shortest design member of its level and orientation")
    split_min_coverage: float = Field(0.6, gt=0, le=1, description="mask share a split piece needs")
    low_tol_in: float = Field(0.8, gt=0, le=6, description="tolerance below a member top, in")
    depth_offset: bool = Field(True, description="estimate and remove the depth-to-design shift")
    foreign_min_share: float = Field(
        0.5, ge=0, le=1, description="a blob off the design: shortest member share it must reach")
    core_in: float = Field(0.5, ge=0, le=3, description="footprint core: shrink from the edges, in")
    placement_search: bool = Field(
        True, description="find each member near its footprint (crew placement), report misplaced")
    member_min_coverage: float = Field(
        0.5, gt=0, le=1, description="share of a footprint core at the member's top: detected")
    end_snap_in: float = Field(1.5, ge=0, le=12, description="extent this near a design end: snap")
    explain_grow_in: float = Field(1.5, ge=0, le=12, description="detected members explain this far")
    track_iou: float = Field(0.3, gt=0, le=1, description="IoU that links a rectangle to a track")
    track_keep_frames: int = Field(3, ge=0, le=100, description="frames an occluded track survives")
    track_smoothing: float = Field(0.5, ge=0, le=1, description="weight of the new corners (EMA)")
    calibration: CalibrationSettings = Field(default_factory=CalibrationSettings)
    placement: PlacementSettings = Field(default_factory=PlacementSettings)
    auto_profile: AutoProfileSettings = Field(default_factory=AutoProfileSettings)

    def weights(self, profile: str) -> ProfileWeights:
        """The segmentation weights of one profile ('indoor' or 'outdoor')."""
        return self.outdoor if profile == "outdoor" else self.indoor
