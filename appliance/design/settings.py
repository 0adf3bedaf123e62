"""Design import settings: construction constants and geometric tolerances."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

LUMBER_DEPTHS = {"2x3": 2.5, "2x4": 3.5, "2x6": 5.5, "2x8": 7.25}


class DesignSettings(BaseModel):
    """How drawings are turned into components (defaults: reference-frame.md)."""

    model_config = ConfigDict(extra="forbid", title="Design import")

    lumber: str = Field(default="2x6", description="Wall lumber when the drawing's notes do not say",
                        pattern=r"^2x(3|4|6|8)$")
    material: str = Field(default="SPF", description="Species group written to physical.material",
                          min_length=1, max_length=40)
    density_kg_m3: float = Field(default=450.0, description="Lumber density for masses", gt=100, lt=1500)
    brace_thickness_in: float = Field(default=0.75, description="Let-in brace thickness (1x stock)",
                                      gt=0, le=1.5)
    ply_thickness_in: float = Field(default=1.5, description="Thickness of one header ply", gt=0, le=3.5)
    lumber_dims_in: tuple[float, ...] = Field(
        default=(1.5, 2.5, 3.5, 5.5, 7.25, 9.25, 11.25),
        description="Actual lumber dimensions a member can show across its long axis")
    tolerance_in: float = Field(default=0.02, description="Geometric tolerance after scaling", gt=0, le=0.25)
    merge_tolerance_in: float = Field(default=0.01, description="Collinear merge tolerance", gt=0, le=0.1)
