"""Capability profiles C_j and coalition feasibility: payload, reach, end-effector, people."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Protocol

from appliance.design.model import Component, Design
from appliance.planning.settings import RobotSettings, TeamSettings

Coalition = frozenset[str]
#: a robot's sweep for a task: its bounding box x0, y0, x1, y1 and the convex polygons
_Sweep = tuple[float, float, float, float, Sequence[Sequence[Sequence[float]]]]


@dataclass(frozen=True)
class Region:
    """A box on the table occupied by a person, design inches [x0, y0, x1, y1]."""

    x0: float
    y0: float
    x1: float
    y1: float

    def overlaps(self, box: Sequence[float], margin: float = 0.0) -> bool:
        """Whether this region, grown by margin, touches the box [x0, y0, x1, y1]."""
        return not (
            box[2] < self.x0 - margin
            or box[0] > self.x1 + margin
            or box[3] < self.y0 - margin
            or box[1] > self.y1 + margin
        )


class Workspace(Protocol):
    """Each robot's own reach and swept region, from its base pose (appliance.execution.workspace)."""

    def near(self, robot: str, cid: str) -> bool:
        """Whether the robot reaches some part of the member at all (a necessary check)."""

    def reaches(self, cid: str, coalition: Sequence[str]) -> bool:
        """Whether every member of the coalition reaches its own pick and place poses."""

    def sweep(self, robot: str, cid: str) -> Sequence[Sequence[Sequence[float]]]:
        """Convex regions (design inches) the robot sweeps for the task: arm, member footprint."""


@dataclass(frozen=True)
class Blocked:
    """Which robot a person keeps from which task: (robot, component) -> the regions in the way."""

    hits: Mapping[tuple[str, str], tuple[Region, ...]] = field(default_factory=dict)
    _by_task: dict[str, frozenset[str]] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        by_task: dict[str, set[str]] = {}
        for robot, cid in self.hits:
            by_task.setdefault(cid, set()).add(robot)
        self._by_task.update({c: frozenset(r) for c, r in by_task.items()})

    def __contains__(self, cid: object) -> bool:
        """Whether a person keeps some robot from this task."""
        return cid in self._by_task

    def __bool__(self) -> bool:
        return bool(self.hits)

    def robots(self, cid: str) -> frozenset[str]:
        """The robots a person keeps from this task."""
        return self._by_task.get(cid, frozenset())

    def waits(self, tasks: Iterable[str], going: Iterable[tuple[str, str]] = ()
              ) -> list[tuple[str, Region, tuple[str, ...]]]:
        """(robot, region, the tasks of `tasks` it keeps the robot from), by robot and region;
        `going`: (robot, task) pairs under way, which finish (left out)."""
        wanted, under_way = set(tasks), set(going)
        grouped: dict[tuple[str, Region], list[str]] = {}
        for (robot, cid), regions in self.hits.items():
            if cid in wanted and (robot, cid) not in under_way:
                for region in regions:
                    grouped.setdefault((robot, region), []).append(cid)
        return [(r, reg, tuple(sorted(c))) for (r, reg), c in sorted(
            grouped.items(), key=lambda kv: (kv[0][0], kv[0][1].x0, kv[0][1].y0))]


NOBODY = Blocked()


def touches(polygon: Sequence[Sequence[float]], region: Region, margin: float = 0.0) -> bool:
    """Whether a convex polygon (design inches) touches the region grown by margin."""
    x0, y0, x1, y1 = region.x0 - margin, region.y0 - margin, region.x1 + margin, region.y1 + margin
    xs, ys = [p[0] for p in polygon], [p[1] for p in polygon]
    if max(xs) < x0 or min(xs) > x1 or max(ys) < y0 or min(ys) > y1:
        return False
    if any(x0 <= p[0] <= x1 and y0 <= p[1] <= y1 for p in polygon):
        return True  # a corner of the polygon is in the region
    box = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
    n = len(polygon)
    for i in range(n):  # separating axes: the polygon's edge normals (the box's are x and y)
        (ax, ay), (bx, by) = polygon[i], polygon[(i + 1) % n]
        nx, ny = ay - by, bx - ax
        poly = [nx * p[0] + ny * p[1] for p in polygon]
        rect = [nx * p[0] + ny * p[1] for p in box]
        if max(rect) < min(poly) or min(rect) > max(poly):
            return False
    return True


def _segment_distance(px: float, py: float, a: Sequence[float], b: Sequence[float]) -> float:
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    norm = dx * dx + dy * dy
    s = 0.0 if norm == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / norm))
    return math.hypot(px - (ax + s * dx), py - (ay + s * dy))


def _inside(px: float, py: float, poly: Sequence[Sequence[float]]) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > py) != (y2 > py) and px < x1 + (py - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def distance_to_footprint(point: Sequence[float], corners: Sequence[Sequence[float]]) -> float:
    """Distance from a point to a member's footprint polygon (0 inside), inches."""
    px, py = point
    if _inside(px, py, corners):
        return 0.0
    return min(
        _segment_distance(px, py, corners[i], corners[(i + 1) % len(corners)])
        for i in range(len(corners))
    )


def reaches(robot: RobotSettings, component: Component) -> bool:
    """Whether the robot, from where it stands, reaches some part of the member."""
    if robot.reach_in is None or robot.station_in is None:
        return True
    return distance_to_footprint(robot.station_in, component.geometry.corners) <= robot.reach_in


class Capability:
    """Static feasibility per component, and the smallest feasible coalitions on demand."""

    def __init__(self, design: Design, team: TeamSettings, workspace: Workspace | None = None) -> None:
        self.team = team
        self.workspace = workspace  # None: the team's station_in / reach_in, people per member
        self.robots = [r.name for r in team.robots]
        self.payload = {r.name: r.payload_kg for r in team.robots}
        self.mass = {c.component_id: c.mass for c in design.components}
        self.bbox = {c.component_id: tuple(c.geometry.bounding_box) for c in design.components}
        self.type = {c.component_id: c.type for c in design.components}
        # Robots that reach the member and carry a tool for its type (payload comes later).
        self.eligible: dict[str, tuple[str, ...]] = {}
        self.out_of_reach: dict[str, tuple[str, ...]] = {}
        for comp in design.components:
            ok: list[str] = []
            far: list[str] = []
            for robot in team.robots:
                if comp.type not in robot.end_effector.handles:
                    continue
                near = (reaches(robot, comp) if workspace is None
                        else workspace.near(robot.name, comp.component_id))
                (ok if near else far).append(robot.name)
            self.eligible[comp.component_id] = tuple(ok)
            self.out_of_reach[comp.component_id] = tuple(far)
        self.eligible_set = {cid: frozenset(r) for cid, r in self.eligible.items()}
        self._cache: dict[tuple[object, ...], tuple[Coalition, ...]] = {}
        self._reach: dict[tuple[str, Coalition], bool] = {}
        self._sweeps: dict[tuple[str, str], _Sweep] = {}

    def zone_regions(self, zones: Iterable[str | Region]) -> list[Region]:
        """Person occupancy as regions; zone names resolve through the team's zones."""
        out: list[Region] = []
        for zone in zones:
            if isinstance(zone, Region):
                out.append(zone)
            elif zone in self.team.zones:
                out.append(Region(*self.team.zones[zone]))
            else:
                raise KeyError(f"unknown zone {zone!r}; known: {sorted(self.team.zones)}")
        return out

    def blocked(self, occupancy: Sequence[Region]) -> Blocked:
        """Who a person (within the team's clearance) keeps from what: per robot workspace."""
        if not occupancy:
            return NOBODY
        margin = self.team.person_clearance_in
        hits: dict[tuple[str, str], tuple[Region, ...]] = {}
        for cid, box in self.bbox.items():
            if self.workspace is None:
                near = tuple(r for r in occupancy if r.overlaps(box, margin))
                hits.update({(robot, cid): near for robot in self.robots if near})
                continue
            for robot in self.eligible[cid]:
                bx0, by0, bx1, by1, sweep = self._sweep(robot, cid)
                near = tuple(r for r in occupancy
                             if bx0 <= r.x1 + margin and r.x0 - margin <= bx1 and by0 <= r.y1 + margin
                             and r.y0 - margin <= by1 and any(touches(p, r, margin) for p in sweep))
                if near:
                    hits[(robot, cid)] = near
        return Blocked(hits)

    def _sweep(self, robot: str, cid: str) -> _Sweep:
        """The robot's sweep for the task with its bounding box (computed once)."""
        hit = self._sweeps.get((robot, cid))
        if hit is None:
            assert self.workspace is not None
            polygons = self.workspace.sweep(robot, cid)
            xs = [p[0] for poly in polygons for p in poly]
            ys = [p[1] for poly in polygons for p in poly]
            hit = self._sweeps[(robot, cid)] = (min(xs), min(ys), max(xs), max(ys), polygons)
        return hit

    def _reaches(self, cid: str, coalition: Coalition) -> bool:
        """Whether every member reaches its own poses (always, without a workspace)."""
        if self.workspace is None:
            return True
        key = (cid, coalition)
        hit = self._reach.get(key)
        if hit is None:
            hit = self._reach[key] = self.workspace.reaches(cid, sorted(coalition))
        return hit

    def smallest_coalitions(self, cid: str, available: frozenset[str]) -> tuple[Coalition, ...]:
        """All feasible coalitions of the smallest feasible size (payload sum >= mass)."""
        members = tuple(r for r in self.eligible[cid] if r in available)
        key: tuple[object, ...] = (members, self.mass[cid]) if self.workspace is None else (cid, members)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        mass = self.mass[cid]
        strongest = sorted((self.payload[r] for r in members), reverse=True)
        result: tuple[Coalition, ...] = ()
        total = 0.0
        for size, cap in enumerate(strongest, start=1):
            total += cap
            if total >= mass:
                result = tuple(
                    frozenset(c)
                    for c in combinations(members, size)
                    if sum(self.payload[r] for r in c) >= mass and self._reaches(cid, frozenset(c))
                )
                if result or self.workspace is None:
                    break
        self._cache[key] = result
        return result

    def feasible(self, cid: str, coalition: Coalition, available: frozenset[str]) -> bool:
        """Whether this coalition can install the component (people are checked separately)."""
        if not coalition or not coalition <= available or not coalition <= self.eligible_set[cid]:
            return False
        payload = self.payload
        return sum([payload[r] for r in coalition]) >= self.mass[cid] and self._reaches(cid, coalition)

    def why_infeasible(self, cid: str, available: frozenset[str],
                       blocked: Blocked | frozenset[str]) -> str:
        """Why no coalition can install the component now (one plain sentence)."""
        kept_out = blocked.robots(cid) if isinstance(blocked, Blocked) else (
            available if cid in blocked else frozenset())
        if kept_out & available:
            return "person in zone"
        able = [r for r in self.robots if self.type[cid] in _handles(self.team, r)]
        if not able:
            return f"no end-effector handles {self.type[cid]}"
        members = [r for r in self.eligible[cid] if r in available]
        if not members:
            if self.out_of_reach[cid]:
                return "out of reach of every available robot"
            return "no robot available"
        cap = sum(self.payload[r] for r in members)
        if cap >= self.mass[cid]:  # strong enough together, but no group reaches its poses
            return "out of reach of every available robot"
        return (
            f"no robot strong enough: {self.mass[cid]:.2f} kg > {cap:.2f} kg payload "
            f"of the robots that can reach it"
        )


def _handles(team: TeamSettings, name: str) -> list[str]:
    for robot in team.robots:
        if robot.name == name:
            return robot.end_effector.handles
    return []
