"""Capability profiles C_j and coalition feasibility: payload, reach, end-effector, people."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations

from appliance.design.model import Component, Design
from appliance.planning.settings import RobotSettings, TeamSettings

Coalition = frozenset[str]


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

    def __init__(self, design: Design, team: TeamSettings) -> None:
        self.team = team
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
                (ok if reaches(robot, comp) else far).append(robot.name)
            self.eligible[comp.component_id] = tuple(ok)
            self.out_of_reach[comp.component_id] = tuple(far)
        self.eligible_set = {cid: frozenset(r) for cid, r in self.eligible.items()}
        self._cache: dict[tuple[tuple[str, ...], float], tuple[Coalition, ...]] = {}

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

    def blocked(self, occupancy: Sequence[Region]) -> frozenset[str]:
        """Components with a person in their zone (within the team's clearance)."""
        if not occupancy:
            return frozenset()
        margin = self.team.person_clearance_in
        return frozenset(
            cid for cid, box in self.bbox.items() if any(r.overlaps(box, margin) for r in occupancy)
        )

    def smallest_coalitions(self, cid: str, available: frozenset[str]) -> tuple[Coalition, ...]:
        """All feasible coalitions of the smallest feasible size (payload sum >= mass)."""
        members = tuple(r for r in self.eligible[cid] if r in available)
        key = (members, self.mass[cid])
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
                    if sum(self.payload[r] for r in c) >= mass
                )
                break
        self._cache[key] = result
        return result

    def feasible(self, cid: str, coalition: Coalition, available: frozenset[str]) -> bool:
        """Whether this coalition can install the component (people are checked separately)."""
        if not coalition or not coalition <= available or not coalition <= self.eligible_set[cid]:
            return False
        payload = self.payload
        return sum([payload[r] for r in coalition]) >= self.mass[cid]

    def why_infeasible(self, cid: str, available: frozenset[str], blocked: frozenset[str]) -> str:
        """Why no coalition can install the component now (one plain sentence)."""
        if cid in blocked:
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
        return (
            f"no robot strong enough: {self.mass[cid]:.2f} kg > {cap:.2f} kg payload "
            f"of the robots that can reach it"
        )


def _handles(team: TeamSettings, name: str) -> list[str]:
    for robot in team.robots:
        if robot.name == name:
            return robot.end_effector.handles
    return []
