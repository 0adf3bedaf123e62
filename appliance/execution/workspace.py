"""Each robot's workspace for the planner: reach from its own base pose, the region it sweeps.

The planner's capability check (`planning.capability.Workspace`) asks three things, all
answered from the execution targets (each robot's base pose and reach in the execution
settings, the workcell's stock): whether a robot reaches some part of a member at all,
whether every member of a coalition reaches the pick and place poses the executor would
send it (`RobotTargets.reachable`), and the regions the robot sweeps for a task: its arm
between the base, its pick at the stock and its grasp point at the place (convex hull, grown
by the arm's half width), and the member's footprint where it is lowered. A person in one of
those keeps that robot, and only that one, from the task.
"""

from __future__ import annotations

from collections.abc import Sequence

from appliance.execution.poses import INCH_M
from appliance.execution.targets import Targets
from appliance.planning.capability import distance_to_footprint

Point = tuple[float, float]


def hull(points: Sequence[Point]) -> list[Point]:
    """Convex hull, counter-clockwise (monotone chain)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def half(seq: Sequence[Point]) -> list[Point]:
        out: list[Point] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return lower[:-1] + upper[:-1]


def grown(polygon: Sequence[Point], by: float) -> list[Point]:
    """A convex polygon grown by at least `by` on every side (corners squared off)."""
    if by <= 0:
        return list(polygon)
    return hull([(x + dx, y + dy) for x, y in polygon for dx in (-by, by) for dy in (-by, by)])


class Workspace:
    """Reach and swept regions of each robot, design inches (planning.capability.Workspace)."""

    def __init__(self, targets: Targets, arm_width_in: float = 8.0) -> None:
        self.targets = targets
        self.arm = arm_width_in / 2

    def _base_in(self, robot: str) -> Point:
        pose = self.targets.base(robot).pose
        return pose.x / INCH_M, pose.y / INCH_M

    def near(self, robot: str, cid: str) -> bool:
        """Whether some part of the member lies within the robot's reach (horizontally)."""
        reach = self.targets.base(robot).reach_m
        if reach is None:
            return True
        corners = self.targets.components[cid].geometry.corners
        return distance_to_footprint(self._base_in(robot), corners) <= reach / INCH_M

    def reaches(self, cid: str, coalition: Sequence[str]) -> bool:
        """Whether each member of the coalition reaches the poses the executor would send it."""
        return all(t.reachable for t in self.targets.for_task(cid, list(coalition)).values())

    def sweep(self, robot: str, cid: str) -> list[list[Point]]:
        """The arm's hull (base, pick at the stock, grasp at the place; grown) and the footprint."""
        poses = self.targets.for_task(cid, [robot])[robot]
        pick, place = poses.design_pick, poses.design_place
        arm = [self._base_in(robot), (pick.x / INCH_M, pick.y / INCH_M),
               (place.x / INCH_M, place.y / INCH_M)]
        corners = [(float(x), float(y)) for x, y in self.targets.components[cid].geometry.corners]
        return [grown(hull(arm), self.arm), hull(corners)]
