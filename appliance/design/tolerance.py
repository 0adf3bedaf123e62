"""A site's framing tolerance: how far off its mark a board may lie before it is misplaced.

Here, below perception and the simulator, so that the product's verdict and the simulator's
truth judge a board by one rule (docs/perception.md, "Placement tolerance").
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field


class PlacementTolerance(BaseModel):
    """A board whose centre lies more than ``misplaced_offset_in`` off its mark, or that is
    turned more than ``misplaced_angle_deg`` so that an end moves more than that offset, is
    misplaced: nothing is built on it until the crew sets it right."""

    model_config = ConfigDict(extra="forbid")

    misplaced_offset_in: float = Field(
        1.0, gt=0.25, le=4.0, description="centre (or end) further off its mark than this: "
        "misplaced, in (default: a stud 1 in off loses the 3/4 in bearing a sheathing joint needs)")
    misplaced_angle_deg: float = Field(
        3.0, gt=0.5, le=10.0, description="turned more than this (and an end moved beyond the "
        "offset): misplaced, degrees")

    def misplaced(self, offset_in: float, angle_deg: float, half_length_in: float) -> bool:
        """Whether a board lying ``offset_in`` off (centre) and turned ``angle_deg`` is off
        its mark."""
        turned = abs(angle_deg) > self.misplaced_angle_deg and (
            half_length_in * math.sin(math.radians(abs(angle_deg))) > self.misplaced_offset_in)
        return abs(offset_in) > self.misplaced_offset_in or turned
