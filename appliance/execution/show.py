"""Show the behaviour trees: ASCII for logs, a JSON snapshot for the status page.

JSON snapshot, schema ``framewright.execution/1``::

    {"schema": "framewright.execution/1",
     "tick": 12,                                 # executor ticks so far
     "robots": [{
        "robot": "cobot_1",
        "state": "busy" | "waiting" | "recovering" | "idle",  # waiting = at a sync point;
                                                 # recovering = putting a member back
        "current": {"component_id": "stud_3", "action": "Pick"} | null,
        "driver": {...},                         # CobotDriver.health()
        "tasks": [{                              # this robot's queue, in execution order
            "component_id": "stud_3", "robots": ["cobot_1"], "cooperative": false,
            "order": 7, "status": "RUNNING" | "SUCCESS" | "FAILURE" | "INVALID",
            "recovery": true,                    # only on a recovery subtree (order -1)
            "actions": [{"name": "Move", "status": "SUCCESS"}, ...]}]}]}

``INVALID`` means not started yet (py_trees' name for it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import py_trees
from py_trees.common import Status

from appliance.execution.behaviours import Recovery, SyncPoint

SCHEMA = "framewright.execution/1"


class Executor(Protocol):
    """What is shown of an :class:`appliance.execution.executor.Executor` (it calls us)."""

    @property
    def tasks(self) -> Mapping[str, Any]: ...  # component id -> task (ctx, order, branches)

    @property
    def queues(self) -> Mapping[str, Any]: ...  # robot -> its queue of task subtrees

    @property
    def drivers(self) -> Mapping[str, Any]: ...  # robot -> CobotDriver

    @property
    def tick_count(self) -> int: ...


def snapshot(executor: Executor) -> dict[str, Any]:
    """Every robot's tree as plain JSON data (schema above)."""
    by_branch = {
        id(branch): (cid, task)
        for cid, task in executor.tasks.items()
        for branch in task.branches.values()
    }
    robots = []
    for robot, queue in executor.queues.items():
        tasks = []
        current: dict[str, Any] | None = None
        state = "idle"
        for branch in queue.children:
            actions = [{"name": a.name, "status": a.status.name} for a in branch.children]
            if isinstance(branch, Recovery):  # put back / let go, then retreat: before new work
                tasks.append({"component_id": branch.ctx.component_id, "robots": [robot],
                              "cooperative": False, "order": -1, "recovery": True,
                              "status": branch.status.name, "actions": actions})
                if branch.status is Status.RUNNING and current is None:
                    running = next((a for a in branch.children if a.status is Status.RUNNING), None)
                    current = {"component_id": branch.ctx.component_id,
                               "action": running.name if running else "waiting"}
                    state = "recovering"
                continue
            cid, task = by_branch[id(branch)]
            tasks.append(
                {
                    "component_id": cid,
                    "robots": sorted(task.ctx.coalition),
                    "cooperative": task.ctx.cooperative,
                    "order": task.order,
                    "status": branch.status.name,
                    "actions": actions,
                }
            )
            if branch.status is Status.RUNNING and current is None:
                running = next((a for a in branch.children if a.status is Status.RUNNING), None)
                current = {"component_id": cid, "action": running.name if running else None}
                state = "waiting" if isinstance(running, SyncPoint) else "busy"
        robots.append(
            {
                "robot": robot,
                "state": state,
                "current": current,
                "driver": executor.drivers[robot].health(),
                "tasks": tasks,
            }
        )
    return {"schema": SCHEMA, "tick": executor.tick_count, "robots": robots}


def ascii_trees(executor: Executor) -> str:
    """Every robot's tree with statuses, as py_trees draws it in ASCII."""
    parts = [
        py_trees.display.ascii_tree(queue, show_status=True).rstrip()
        for queue in executor.queues.values()
    ]
    return "\n".join(parts) + "\n"


def render_trace(
    trace: list[dict[str, str | None]],
    type_of: dict[str, str],
    colors: dict[str, tuple[int, int, int]],
    marks: list[int] | None = None,
    cell_px: int = 12,
) -> Any:
    """An execution trace as an RGB image: one row per robot, one column per cycle.

    Cells are coloured by the member type being worked on (design colours); a red tick
    above a column marks a replanning iteration (E_t != None).
    """
    import cv2
    import numpy as np

    robots = sorted({r for row in trace for r in row})
    label_w, top = 90, 18
    width = label_w + cell_px * max(len(trace), 1) + 10
    height = top + (cell_px + 6) * len(robots) + 22
    img = np.full((height, width, 3), 255, np.uint8)
    for k, robot in enumerate(robots):
        y = top + k * (cell_px + 6)
        cv2.putText(img, robot, (4, y + cell_px - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1)
        for t, row in enumerate(trace):
            cid = row.get(robot)
            x = label_w + t * cell_px
            color = colors.get(type_of.get(cid, ""), (200, 200, 200)) if cid else (240, 240, 240)
            cv2.rectangle(img, (x, y), (x + cell_px - 2, y + cell_px), color, -1)
    for t in marks or []:
        x = label_w + t * cell_px + cell_px // 2
        cv2.line(img, (x, 4), (x, top - 4), (220, 0, 0), 2)
    for t in range(0, len(trace), 10):
        x = label_w + t * cell_px
        cv2.putText(img, str(t), (x, height - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    return img
