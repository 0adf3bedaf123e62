"""What perception hands to the agents: design-aligned rectangles and per-component evidence."""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field


class Rectangle(BaseModel):
    """One detected rectangle in design inches (rectangles.json entry)."""

    model_config = ConfigDict(extra="allow")

    id: str = Field(..., pattern=r"^P\d+$")
    corners: list[list[float]] = Field(..., min_length=4, max_length=4)
    center: list[float] = Field(..., min_length=2, max_length=2)
    size: list[float] = Field(..., min_length=2, max_length=2, description="[length, width] in")
    orientation_deg: float = Field(..., description="long-axis angle, degrees in [0, 180)")
    height_in: float | None = Field(None, description="mean height above the table from depth")
    depth_coverage: float = Field(0.0, ge=0, le=1, description="share of pixels with valid depth")
    color: dict[str, float] = Field(default_factory=dict, description="colour statistics (Lab)")


class ComponentEvidence(BaseModel):
    """What depth and colour say inside one design component's own footprint."""

    model_config = ConfigDict(extra="allow")

    component_id: str
    pixels: int = 0
    at_top: float = Field(0.0, description="share of pixels at the member's expected top height")
    at_table: float = Field(0.0, description="share of pixels at table height (member absent)")
    occluded: float = Field(0.0, description="share of pixels nearer the camera than the member")
    no_depth: float = Field(0.0, description="share of pixels without depth")
    lumber_color: float = Field(0.0, description="share of pixels whose colour looks like lumber")


class Perception(BaseModel):
    """The whole perception result for one frame (rectangles.json)."""

    model_config = ConfigDict(extra="allow")

    design: str
    profile: str
    rectangles: list[Rectangle]
    evidence: list[ComponentEvidence] = Field(default_factory=list)
    timings_ms: dict[str, float] = Field(default_factory=dict)
    people: list[list[float]] = Field(
        default_factory=list, description="boxes [x0, y0, x1, y1] in of people / arms above the frame"
    )

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.model_dump(mode="json"), indent=1) + "\n")
