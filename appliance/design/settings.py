"""Design import settings: construction constants and geometric tolerances."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from appliance.design.lumber import SIZE_PATTERN

LUMBER_DEPTHS = {"2x3": 2.5, "2x4": 3.5, "2x6": 5.5, "2x8": 7.25}


class DesignSettings(BaseModel):
    """How drawings are turned into components (defaults: reference-frame.md)."""

    model_config = ConfigDict(extra="forbid", title="Design import")

    lumber: str = Field(default="2x6", description=(
        "Wall lumber (2x4, 2x6, metric 38x89 ...). Set here, it overrides the drawing's notes; "
        "left unset, it is the default when the drawing does not say"), pattern=SIZE_PATTERN)
    material: str = Field(default="SPF", description="Species group written to physical.material",
                          min_length=1, max_length=40)
    density_kg_m3: float = Field(default=450.0, description="Lumber density for masses", gt=100, lt=1500)
    brace_thickness_in: float = Field(default=0.75, description="Let-in brace thickness (1x stock)",
                                      gt=0, le=1.5)
    ply_thickness_in: float = Field(default=1.5, description="Thickness of one ply of a built-up member",
                                    gt=0, le=3.5)
    ply_tolerance_in: float = Field(default=0.0625, description=(
        "Outlines this close are the same member (drafting tolerance): plies, never overlaps"),
        gt=0, le=0.25)
    lumber_dims_in: tuple[float, ...] = Field(
        default=(1.5, 2.5, 3.5, 5.5, 7.25, 9.25, 11.25),
        description="Actual lumber dimensions a member can show across its long axis")
    tolerance_in: float = Field(default=0.02, description="Geometric tolerance after scaling", gt=0, le=0.25)
    merge_tolerance_in: float = Field(default=0.01, description="Collinear merge tolerance", gt=0, le=0.1)
