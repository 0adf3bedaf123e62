"""Task subtrees: Move -> Pick -> Install alone; together Move -> Co-Pick -> Sync -> Co-Install ->
Placed -> Release; and the recovery subtree (put back or let go where placed, then retreat)."""

from __future__ import annotations

import time
from collections.abc import Callable

import py_trees

from appliance.execution.behaviours import CobotAction, Recovery, SyncPoint, TaskContext
from appliance.execution.driver import CobotDriver, Motion


def motion_for(robot: str, kind: str, task: TaskContext, partners: tuple[str, ...] = ()) -> Motion:
    """The motion of one action with this robot's poses (base frame) from the task's targets."""
    cid = task.component_id
    t = task.targets.get(robot)
    if t is None:  # no design poses (bare executor in tests): a motion without a target
        return Motion(kind, cid, partners=partners)
    a = t.approach_m
    if kind == "move":
        return Motion(kind, cid, t.pick.raised(a), partners=partners,
                      design_target=t.design_pick.raised(a))
    if kind in ("pick", "co_pick", "put_back"):
        return Motion(kind, cid, t.pick, a, partners=partners, design_target=t.design_pick)
    if kind == "retreat":
        return Motion(kind, cid, t.home, partners=partners)
    if kind == "co_install":  # place and keep holding: no retreat until all are placed
        return Motion(kind, cid, t.place, a, "keep", 0.0, partners, t.design_place)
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
