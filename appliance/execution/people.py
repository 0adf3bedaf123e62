"""People in the loop: what perception sees above the frame becomes regions the planner avoids.

Perception finds people over the frame as boxes in design inches (`Perception.people`,
`appliance.perception.people`). Each box becomes a `Region` for
`Planner.update(occupancy=...)`, whose `blocked()` check keeps each robot whose workspace for
a task (arm from base over the stock to the place, the member's footprint;
`execution.workspace`) comes within the team's clearance of it out of that task. A box lying
wholly where a working robot sweeps for its task is skipped (that is the robot's own arm).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

from appliance.planning.capability import Region

#: without a workspace, a robot's own arm is within this of the member it works on, inches
OWN_ARM_IN = 6.0

Sweep = Callable[[str, str], Sequence[Sequence[Sequence[float]]]]


def _iou(a: Sequence[float], b: Sequence[float]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


class PeopleTracker:
    """People boxes per cycle -> regions; learns what stands still from the start (clutter, a
    parked arm) as background, and holds a region a few cycles after the person left."""

    def __init__(self, boxes: Mapping[str, Sequence[float]], hold_cycles: int = 2,
                 enabled: bool = True, baseline_frames: int = 3, sweep: Sweep | None = None) -> None:
        self.boxes = dict(boxes)
        self.hold = hold_cycles
        self.enabled = enabled
        self.baseline_frames = baseline_frames
        self.sweep = sweep  # (robot, task) -> the regions its arm sweeps (execution.workspace)
        self.background: list[Sequence[float]] = []
        self.frames = 0
        self.seen: dict[Region, int] = {}  # a person's region -> the cycle it was last seen
        self.cycle = 0
        self.regions: list[Region] = []
        self.people: list[Sequence[float]] = []

    def update(self, people: Iterable[Sequence[float]] | None,
               robots_at: Mapping[str, str | None] | Iterable[str | None] = ()) -> list[Region]:
        """This cycle's regions; `people` None = no frame this cycle (keep what was seen);
        `robots_at`: robot -> the task it works on (or just the tasks)."""
        self.cycle += 1
        if not self.enabled:
            return []
        if people is not None:
            boxes = [list(map(float, b)) for b in people]
            self.frames += 1
            if self.frames <= self.baseline_frames:  # what is there from the start is the scene
                self.background += [b for b in boxes if all(_iou(b, k) < 0.5 for k in self.background)]
            working = list(robots_at.items() if isinstance(robots_at, Mapping)
                           else ((None, c) for c in robots_at))
            self.people = [b for b in boxes if all(_iou(b, k) < 0.5 for k in self.background)
                           and not self._own_arm(b, working)]
            for box in self.people:  # the same person, moved: their older box goes
                self.seen = {r: t for r, t in self.seen.items() if t == self.cycle or not r.overlaps(box)}
                self.seen[Region(*box)] = self.cycle
        self.seen = {r: t for r, t in self.seen.items() if self.cycle - t <= self.hold}
        self.regions = sorted(self.seen, key=lambda r: (r.x0, r.y0, r.x1, r.y1))
        return self.regions

    def _own_arm(self, box: Sequence[float], working: Iterable[tuple[str | None, str | None]]) -> bool:
        """Whether the box lies wholly where a working robot's arm is (its own sweep for its task,
        or the member's box grown by OWN_ARM_IN without a workspace)."""
        corners = ((box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3]))
        for robot, cid in working:
            if not cid or cid not in self.boxes:
                continue
            if self.sweep is not None and robot is not None:
                polygons = self.sweep(robot, cid)
            else:
                x0, y0, x1, y1 = self.boxes[cid]
                m = OWN_ARM_IN
                polygons = [((x0 - m, y0 - m), (x1 + m, y0 - m), (x1 + m, y1 + m), (x0 - m, y1 + m))]
            if any(all(_contains(p, c) for c in corners) for p in polygons):
                return True
        return False


def _contains(polygon: Sequence[Sequence[float]], point: Sequence[float]) -> bool:
    """Whether a convex counter-clockwise polygon holds the point (edges included)."""
    n = len(polygon)
    px, py = point
    for i in range(n):
        (ax, ay), (bx, by) = polygon[i], polygon[(i + 1) % n]
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < -1e-9:
            return False
    return n >= 3
