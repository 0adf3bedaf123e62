"""Task subtrees: Move -> Pick -> Install alone; together Move -> Co-Pick -> Sync -> Co-Install ->
Placed -> Release; and the recovery subtree (put back or let go where placed, then retreat)."""

from __future__ import annotations

import time
from collections.abc import Callable

import py_trees

from appliance.execution.behaviours import CobotAction, Recovery, SyncPoint, TaskContext
from appliance.execution.driver import CobotDriver, Motion
from appliance.execution.safety.supervision import travel_s

#: a carried member moves at this tool speed (m/s) and acceleration (m/s^2): the co-lift's
#: shared time base (both ends take the slowest end's time)
CARRY_SPEED_MPS, CARRY_ACCEL_MPS2 = 0.25, 0.5


def carry_duration(task: TaskContext) -> float | None:
    """The co-install's shared duration: the slowest end, stock to place, at the carry speed."""
    legs = [t.pick.distance(t.place.raised(t.approach_m)) + t.approach_m
            for t in task.targets.values()]
    return max(travel_s(d, CARRY_SPEED_MPS, CARRY_ACCEL_MPS2) for d in legs) if legs else None


def motion_for(robot: str, kind: str, task: TaskContext, partners: tuple[str, ...] = ()) -> Motion:
    """The motion of one action with this robot's poses (base frame) from the task's targets.

    A co-pick grasps and stays at the stock (no lift alone); the co-install leaves the stock
    with every end on one time base (`duration_s`), after the lift barrier."""
    cid = task.component_id
    t = task.targets.get(robot)
    if t is None:  # no design poses (bare executor in tests): a motion without a target
        return Motion(kind, cid, partners=partners)
    a = t.approach_m
    if kind == "move":
        return Motion(kind, cid, t.pick.raised(a), partners=partners,
                      design_target=t.design_pick.raised(a))
    if kind == "co_pick":
        return Motion(kind, cid, t.pick, a, "close", 0.0, partners, t.design_pick)
    if kind in ("pick", "put_back"):
        return Motion(kind, cid, t.pick, a, partners=partners, design_target=t.design_pick)
    if kind == "retreat":
        return Motion(kind, cid, t.home, partners=partners)
    if kind == "co_install":  # place and keep holding: no retreat until all are placed
        return Motion(kind, cid, t.place, a, "keep", 0.0, partners, t.design_place,
                      duration_s=carry_duration(task))
    if kind == "release":
        return Motion(kind, cid, t.place, 0.0, "open", a, partners, t.design_place)
    return Motion(kind, cid, t.place, a, partners=partners, design_target=t.design_place)


def build_branch(
    robot: str,
    driver: CobotDriver,
    task: TaskContext,
    clock: Callable[[], float] = time.monotonic,
    sync_timeout: float = float("inf"),
) -> py_trees.composites.Sequence:
    """The subtree one robot runs for one task (its branch of a cooperative task)."""
    cid = task.component_id
    partners = tuple(sorted(task.coalition - {robot}))

    def action(label: str, kind: str) -> CobotAction:
        return CobotAction(label, robot, driver, motion_for(robot, kind, task, partners), task)

    if task.cooperative:
        children: list[py_trees.behaviour.Behaviour] = [
            action("Move", "move"),
            action("Co-Pick", "co_pick"),
            SyncPoint("Sync", robot, task, "lift", sync_timeout, clock),
            action("Co-Install", "co_install"),
            SyncPoint("Placed", robot, task, "placed", sync_timeout, clock),
            action("Release", "release"),
        ]
        name = f"co-install {cid} [{'+'.join(sorted(task.coalition))}]"
    else:
        children = [action("Move", "move"), action("Pick", "pick"), action("Install", "install")]
        name = f"install {cid}"
    return py_trees.composites.Sequence(name=name, memory=True, children=children)


def build_recovery(robot: str, driver: CobotDriver, task: TaskContext) -> Recovery:
    """Hold (the cancel already stopped it), then put the member back if it carries it, or let
    go where it is (placed, or a grasp cut short at the stock), then retreat (ActionModel.recovery)."""
    ctx = TaskContext(task.component_id, frozenset({robot}),
                      {robot: task.targets[robot]} if robot in task.targets else {})
    ctx.holding.add(robot)
    if robot in task.placed:
        first = CobotAction("Let go", robot, driver, motion_for(robot, "release", ctx), ctx)
    elif robot in task.holding:
        first = CobotAction("Put back", robot, driver, motion_for(robot, "put_back", ctx), ctx)
    else:  # grasping at the stock: open there and rise
        t = ctx.targets.get(robot)
        motion = (Motion("release", task.component_id, t.pick, 0.0, "open", t.approach_m,
                         design_target=t.design_pick) if t is not None
                  else Motion("release", task.component_id))
        first = CobotAction("Let go", robot, driver, motion, ctx)
    retreat = CobotAction("Retreat", robot, driver, motion_for(robot, "retreat", ctx), ctx)
    return Recovery(robot, driver, ctx, [first, retreat])
