"""The design's lumber size checked against what the camera sees.

A wall imported with the wrong lumber (a 2x4 frame whose design says 2x6) puts every
member's top at the wrong height, so perception finds nothing "at its top" and would
report a built frame as absent. Here the heights the evidence measured inside the
members' own footprints are compared with the design: when the members that show a
surface stand consistently at one height that is not the design's, that is an attention
("members stand 3.5 in high, the design says 5.5 in: is the lumber size right?"). The
design is never adapted silently: the crew fixes it or confirms.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from appliance.design.lumber import NOMINAL_DEPTHS

MIN_HEIGHT_IN = 1.0  # below this a footprint shows the table: the member is absent
MAX_HEIGHT_IN = 12.0  # above this it is a person, a tool, a stack: not a member's top
MIN_MEMBERS = 3
AGREE_SHARE = 0.6  # this share of the standing members must be off the design, at one height
SPREAD_IN = 0.5  # how tightly they agree (median absolute deviation)
OFF_IN = 0.9  # how far from the design's height counts as a different size


@dataclass
class LumberCheck:
    """What the check found: how many members stand, how high, the design's height."""

    design_in: float
    standing: int  # members with a surface at member height in their footprint
    measured_in: float | None = None  # their common height when it is not the design's
    agreeing: int = 0

    @property
    def mismatch(self) -> bool:
        """The members stand consistently at another height than the design says."""
        return self.measured_in is not None

    @property
    def message(self) -> str:
        """The attention text for the crew."""
        if self.measured_in is None:
            return f"members stand at the design's {self.design_in:g} in"
        size = next((f" ({n} lumber is {d:g} in)" for n, d in
                     ((f"2x{k}", v) for k, v in NOMINAL_DEPTHS.items())
                     if abs(d - self.measured_in) <= 0.3), "")
        return (f"members stand {self.measured_in:.1f} in high, the design says "
                f"{self.design_in:g} in: is the lumber size right?{size}")

    def as_dict(self) -> dict[str, Any]:
        """For events and state.json."""
        return {"code": "LUMBER_MISMATCH" if self.mismatch else "LUMBER_OK",
                "message": self.message, "design_in": self.design_in,
                "measured_in": self.measured_in, "standing": self.standing,
                "agreeing": self.agreeing}


def check_lumber(design: Any, evidence: list[Any]) -> LumberCheck | None:
    """Compare the evidence heights of full-depth members with the design's depth; None
    when too few members stand to tell."""
    tops = Counter(round(c.geometry.z_range[1], 2) for c in design.components
                   if c.geometry.z_range[0] == 0 and c.type not in {"header", "diagonal_brace"})
    if not tops:
        return None
    depth = tops.most_common(1)[0][0]
    full = {c.component_id for c in design.components if c.geometry.z_range[0] == 0
            and round(c.geometry.z_range[1], 2) == depth
            and c.type not in {"header", "diagonal_brace"}}
    heights = np.array([e.height_in for e in evidence if e.component_id in full
                        and e.height_in is not None
                        and MIN_HEIGHT_IN <= e.height_in <= MAX_HEIGHT_IN], dtype=float)
    if heights.size < MIN_MEMBERS:
        return None
    result = LumberCheck(design_in=float(depth), standing=int(heights.size))
    off = heights[np.abs(heights - depth) > OFF_IN]
    if off.size < max(MIN_MEMBERS, AGREE_SHARE * heights.size):
        return result
    level = float(np.median(off))
    agree = off[np.abs(off - level) <= 3 * SPREAD_IN]
    if (agree.size >= max(MIN_MEMBERS, AGREE_SHARE * heights.size)
            and float(np.median(np.abs(agree - level))) <= SPREAD_IN):
        result.measured_in = round(float(np.median(agree)), 1)
        result.agreeing = int(agree.size)
    return result


def attend(health: Any, event: Any, check: LumberCheck | None) -> None:
    """The service's side: raise the attention (one event) on a mismatch, clear it once the
    members are seen standing at the design's height."""
    if check is None:
        return
    current = health.attention.get("lumber")
    if check.mismatch:
        if current != check.message:
            health.raise_attention("lumber", check.message)
            event("attention", "attention", check.message, check.as_dict())
    elif current is not None and check.standing >= MIN_MEMBERS:
        health.clear_attention("lumber")
        event("attention_cleared", "info", check.message, check.as_dict())
