"""Task subtrees: Move -> Pick -> Install alone, or Move -> Co-Pick -> Sync -> Co-Install together."""

from __future__ import annotations

import py_trees

from appliance.execution.behaviours import CobotAction, SyncPoint, TaskContext
from appliance.execution.driver import CobotDriver, Motion


def build_branch(robot: str, driver: CobotDriver, task: TaskContext) -> py_trees.composites.Sequence:
    """The subtree one robot runs for one task (its branch of a cooperative task)."""
    cid = task.component_id
    partners = tuple(sorted(task.coalition - {robot}))

    def action(label: str, kind: str) -> CobotAction:
        motion = Motion(kind, cid, task.target_in, partners)
        return CobotAction(label, robot, driver, motion, task)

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
