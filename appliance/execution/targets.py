"""Task poses a robot can use: pick at the stock, place from the SCM, one grasp point per member.

Everything is computed in the design frame (metres) and then expressed in each robot's
base frame. A coalition's grasp points are spread along the member's length and handed
out in the order the robots stand along it, so their arms never cross.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from appliance.design.model import Component, Design
from appliance.execution.poses import INCH_M, TOOL_DOWN, Pose
from appliance.execution.settings import ExecutionSettings, TargetSettings

#: a stock location as (name, design-frame top-of-stack pose, types or None, drop only)
Stock = tuple[str, Pose, frozenset[str] | None, bool]

DEFAULT_STOCK: tuple[Stock, ...] = (
    ("south", Pose(3.05, -1.0, 0.0), None, False),
    ("north", Pose(3.05, 3.5, 0.0), None, False),
)


@dataclass(frozen=True)
class RobotTargets:
    """One robot's poses for one task, in its base frame (design-frame copies for display)."""

    robot: str
    component_id: str
    grasp: int  # index of this robot's grasp point, 0..count-1 along the member
    count: int
    pick: Pose
    place: Pose
    home: Pose
    approach_m: float
    design_pick: Pose
    design_place: Pose
    stock: str
    reachable: bool = True
    unreachable: str = ""


@dataclass(frozen=True)
class RobotBase:
    """Where a robot stands (design frame), its home pose (base frame) and reach (m, None = any)."""

    pose: Pose
    home: Pose
    reach_m: float | None = None


def grasp_offsets(length_m: float, count: int, margin: float) -> list[float]:
    """Grasp points along a member (metres from its centre), spread evenly inside the margins."""
    if count <= 1:
        return [0.0]
    half = length_m / 2 * (1 - 2 * margin)
    return [-half + 2 * half * i / (count - 1) for i in range(count)]


def stock_from_workcell(workcell: object) -> tuple[Stock, ...]:
    """The workcell's stock locations (the shipped defaults when it has none)."""
    stock = getattr(workcell, "stock", None)
    if not stock:
        return DEFAULT_STOCK
    return tuple(
        (s.name, Pose(s.center[0], s.center[1], s.center[2], yaw=math.radians(s.yaw_deg)),
         frozenset(s.types) if s.types else None, s.drop)
        for s in stock
    )


def default_base(station_in: Sequence[float] | None, design: Design | None) -> Pose:
    """A base pose from the team's station (inches), on the table plane, facing the frame centre."""
    if station_in is None:
        return Pose()
    x, y = station_in[0] * INCH_M, station_in[1] * INCH_M
    if design is None or not design.components:
        return Pose(x, y, 0.0)
    x0, y0, x1, y1 = design.extent()
    cx, cy = (x0 + x1) / 2 * INCH_M, (y0 + y1) / 2 * INCH_M
    return Pose(x, y, 0.0, yaw=math.atan2(cy - y, cx - x))


def robot_bases(team: object, settings: ExecutionSettings, design: Design | None) -> dict[str, RobotBase]:
    """Every team robot's base pose, home and reach from execution settings (or the team's station)."""
    out: dict[str, RobotBase] = {}
    for robot in getattr(team, "robots", []):
        cell = settings.cell(robot.name)
        pose = (Pose.from_list(cell.base) if cell.base is not None
                else default_base(robot.station_in, design))
        home = Pose.from_list(cell.home, robot.name) if cell.home is not None else Pose(
            0.4, 0.0, 0.5, roll=TOOL_DOWN, frame=robot.name)
        reach = cell.reach_m
        if reach is None and robot.reach_in is not None:
            reach = robot.reach_in * INCH_M
        out[robot.name] = RobotBase(pose, home, reach)
    return out


class Targets:
    """Per-robot task poses for one design, stock layout and set of robot bases."""

    def __init__(
        self,
        design: Design,
        bases: Mapping[str, RobotBase],
        stock: Sequence[Stock] = DEFAULT_STOCK,
        settings: TargetSettings | None = None,
    ) -> None:
        self.components = design.by_id()
        self.bases = dict(bases)
        self.stock = [s for s in stock if not s[3]] or list(DEFAULT_STOCK)
        self.settings = settings or TargetSettings()

    def base(self, robot: str) -> RobotBase:
        """A robot's base (the design origin when it has none configured)."""
        return self.bases.get(robot) or RobotBase(Pose(), Pose(0.4, 0, 0.5, roll=TOOL_DOWN, frame=robot))

    def stock_for(self, comp: Component, robots: Sequence[str]) -> Stock:
        """The stack holding this type nearest to the robots' bases (mean position)."""
        holding = [s for s in self.stock if s[2] is None or comp.type in s[2]] or self.stock
        bases = [self.base(r).pose for r in robots]
        mx = sum(b.x for b in bases) / len(bases)
        my = sum(b.y for b in bases) / len(bases)
        return min(holding, key=lambda s: math.hypot(s[1].x - mx, s[1].y - my))

    def for_task(self, component_id: str, coalition: Sequence[str]) -> dict[str, RobotTargets]:
        """Pick, place and home poses for every coalition member, in each robot's base frame."""
        comp = self.components[component_id]
        geo = comp.geometry
        length = float(geo.length) * INCH_M
        theta = math.radians(float(geo.orientation_deg))
        ux, uy = math.cos(theta), math.sin(theta)
        cx, cy = (float(v) * INCH_M for v in geo.center)
        top = float(geo.z_range[1]) * INCH_M
        robots = sorted(coalition)
        # hand grasp points out in the order the robots stand along the member's axis
        along = sorted(robots, key=lambda r: (self.base(r).pose.x - cx) * ux + (self.base(r).pose.y - cy) * uy)
        offsets = grasp_offsets(length, len(robots), self.settings.grasp_margin)
        name, stack, _, _ = self.stock_for(comp, robots)
        height = float(geo.z_range[1] - geo.z_range[0]) * INCH_M
        out: dict[str, RobotTargets] = {}
        for index, robot in enumerate(along):
            s = offsets[index]
            place = Pose(cx + s * ux, cy + s * uy, top, TOOL_DOWN, 0.0, theta)
            pick = Pose(stack.x + s * math.cos(stack.yaw), stack.y + s * math.sin(stack.yaw),
                        stack.z + height, TOOL_DOWN, 0.0, stack.yaw)
            base = self.base(robot)
            far = self._out_of_reach(base, (pick, place))
            out[robot] = RobotTargets(
                robot, component_id, index, len(robots),
                pick.relative_to(base.pose, robot), place.relative_to(base.pose, robot),
                base.home, self.settings.approach_m, pick, place, name,
                reachable=not far, unreachable=far,
            )
        return out

    def _out_of_reach(self, base: RobotBase, poses: Sequence[Pose]) -> str:
        if base.reach_m is None:
            return ""
        for pose in poses:
            d = pose.raised(self.settings.approach_m).distance(base.pose)
            if d > base.reach_m:
                return f"{pose} is {d:.2f} m from the base (reach {base.reach_m:.2f} m)"
        return ""


def build_targets(design: Design, team: object, settings: ExecutionSettings,
                  workcell: object | None = None) -> Targets:
    """The task poses of a site: robot bases from execution settings, stock from the workcell."""
    stock = stock_from_workcell(workcell) if workcell is not None else DEFAULT_STOCK
    return Targets(design, robot_bases(team, settings, design), stock, settings.targets)
