"""People in the loop: what perception sees above the frame becomes regions the planner avoids.

Perception reports, per member footprint, the share of pixels nearer the camera than the
member's top (`ComponentEvidence.occluded`: a person leaning over, an arm, a tool held up).
A footprint covered enough is occupied; the member a robot is working on right now is
skipped (that is the robot's own arm). Each occupied footprint becomes a `Region` for
`Planner.update(occupancy=...)`, whose `blocked()` check keeps the team's clearance around it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from appliance.planning.capability import Region


def occupied_components(evidence: Iterable[Any], min_share: float) -> list[str]:
    """Members whose footprint is covered by something above it (share >= min_share)."""
    return sorted(e.component_id for e in evidence if float(e.occluded) >= min_share)


def occupancy_regions(
    boxes: Mapping[str, Sequence[float]],
    occupied: Iterable[str],
    robots_at: Iterable[str | None] = (),
) -> list[Region]:
    """Design-inch regions of the occupied footprints, leaving out the members robots work on."""
    own = {c for c in robots_at if c}
    return [Region(*map(float, boxes[c])) for c in sorted(set(occupied) - own) if c in boxes]


class PeopleTracker:
    """Occupied members per cycle, held for a few cycles after the person leaves (no flicker)."""

    def __init__(self, boxes: Mapping[str, Sequence[float]], hold_cycles: int = 2,
                 enabled: bool = True) -> None:
        self.boxes = dict(boxes)
        self.hold = hold_cycles
        self.enabled = enabled
        self.seen: dict[str, int] = {}
        self.cycle = 0
        self.regions: list[Region] = []

    def update(self, occupied: Iterable[str] | None, robots_at: Iterable[str | None] = ()) -> list[Region]:
        """This cycle's regions; `occupied` None = no frame this cycle (keep what was seen)."""
        self.cycle += 1
        if not self.enabled:
            return []
        if occupied is not None:
            for cid in occupied:
                self.seen[cid] = self.cycle
        self.seen = {c: t for c, t in self.seen.items() if self.cycle - t <= self.hold}
        self.regions = occupancy_regions(self.boxes, self.seen, robots_at)
        return self.regions
