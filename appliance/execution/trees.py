"""Task subtrees: Move -> Pick -> Install alone, or Move -> Co-Pick -> Sync -> Co-Install together."""

from __future__ import annotations

import py_trees

from appliance.execution.behaviours import CobotAction, SyncPoint, TaskContext
from appliance.execution.driver import CobotDriver, Motion


def motion_for(robot: str, kind: str, task: TaskContext, partners: tuple[str, ...] = ()) -> Motion:
    """The motion of one action with this robot's poses (base frame) from the task's targets."""
    cid = task.component_id
    t = task.targets.get(robot)
    if t is None:  # no design poses (bare executor in tests): a motion without a target
        return Motion(kind, cid, partners=partners)
    if kind == "move":
        return Motion(kind, cid, t.pick.raised(t.approach_m), 0.0, partners=partners,
                      design_target=t.design_pick.raised(t.approach_m))
    if kind in ("pick", "co_pick", "put_back"):
        return Motion(kind, cid, t.pick, t.approach_m, partners=partners, design_target=t.design_pick)
    if kind == "retreat":
        return Motion(kind, cid, t.home, 0.0, partners=partners)
    return Motion(kind, cid, t.place, t.approach_m, partners=partners, design_target=t.design_place)


def build_branch(robot: str, driver: CobotDriver, task: TaskContext) -> py_trees.composites.Sequence:
    """The subtree one robot runs for one task (its branch of a cooperative task)."""
    cid = task.component_id
    partners = tuple(sorted(task.coalition - {robot}))

    def action(label: str, kind: str) -> CobotAction:
        return CobotAction(label, robot, driver, motion_for(robot, kind, task, partners), task)

    if task.cooperative:
        children: list[py_trees.behaviour.Behaviour] = [
            action("Move", "move"),
            action("Co-Pick", "co_pick"),
            SyncPoint("Sync", robot, task),
            action("Co-Install", "co_install"),
        ]
        name = f"co-install {cid} [{'+'.join(sorted(task.coalition))}]"
    else:
        children = [action("Move", "move"), action("Pick", "pick"), action("Install", "install")]
        name = f"install {cid}"
    return py_trees.composites.Sequence(name=name, memory=True, children=children)
