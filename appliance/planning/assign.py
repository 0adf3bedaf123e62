"""How new frontier tasks get robots: list scheduling over the robots' queued work.

Kept assignments are never touched (minimal change); only tasks without a coalition are
placed. Each robot's queue is estimated in cycles from the action model (its kept tasks in
execution order, a coalition starting when its last member is free); then new tasks, in
priority order (longest chain of work to the end of the assembly, perception lags included),
each take the smallest feasible coalition that can start them earliest. A coalition task
thereby waits for the robots it needs instead of being stacked on one busy robot, and a
task that opens a long chain goes to whoever is free first.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from appliance.planning.actions import ActionModel
from appliance.planning.capability import Coalition


def chain_priority(
    prereq: Mapping[str, tuple[str, ...]],
    mass: Mapping[str, float],
    coop: Callable[[str], bool],
    model: ActionModel,
) -> dict[str, tuple[Any, ...]]:
    """Sort key per task: longest remaining chain in cycles first, then more dependents, heavier."""
    dependents: dict[str, list[str]] = {c: [] for c in prereq}
    for cid, pre in prereq.items():
        for p in pre:
            dependents[p].append(cid)
    tail: dict[str, int] = {}
    below: dict[str, set[str]] = {}
    pending = [c for c in prereq if not dependents[c]]
    waiting = {c: len(dependents[c]) for c in prereq}
    while pending:  # from the last tasks back to the first
        cid = pending.pop()
        tail[cid] = model.task_cycles(coop(cid)) + max(
            (model.lag + tail[d] for d in dependents[cid]), default=0
        )
        below[cid] = set(dependents[cid]).union(*(below[d] for d in dependents[cid]))
        for p in prereq[cid]:
            waiting[p] -= 1
            if waiting[p] == 0:
                pending.append(p)
    if len(tail) != len(prereq):
        raise ValueError("prerequisite cycle")
    index = {cid: i for i, cid in enumerate(prereq)}
    return {c: (-tail[c], -len(below[c]), -mass[c], index[c]) for c in prereq}


def place_new(
    kept: Mapping[str, Coalition],
    choices: Mapping[str, tuple[Coalition, ...]],
    priority: Mapping[str, tuple[Any, ...]],
    duration: Callable[[Coalition], int],
    robots: tuple[str, ...],
    working: Mapping[str, tuple[str, float]] | None = None,
    scarcity: Mapping[str, int] | None = None,
    rng: random.Random | None = None,
) -> dict[str, Coalition]:
    """A coalition for every task in `choices`, the earliest-starting one; `kept` stays as it is.

    working: robot -> (task it is on, cycles left); without it every kept task counts whole.
    scarcity: robot -> members only it can serve; on equal starts the less needed robots go.
    rng: break the remaining ties at random (a from-scratch planner has no reason to prefer
    the robot that already had the task); None = by robot name.
    """
    working = working or {}
    scarcity = scarcity or {}
    free: dict[str, float] = dict.fromkeys(robots, 0.0)
    running: set[tuple[str, str]] = set()
    for robot, (task, left) in working.items():
        if robot in free and task in kept:
            free[robot] = max(0.0, float(left))
            running.add((robot, task))
    for cid in sorted(kept, key=priority.__getitem__):
        rest = frozenset(r for r in kept[cid] if (r, cid) not in running)
        if rest:
            _book(free, rest, duration(kept[cid]))
    out: dict[str, Coalition] = {}
    for cid in sorted(choices, key=priority.__getitem__):

        def key(co: Coalition) -> tuple[Any, ...]:
            tie: Any = rng.random() if rng is not None else tuple(sorted(co))
            need = sum(scarcity.get(r, 0) for r in co)
            return (max(free[r] for r in co), need, sum(free[r] for r in co), tie)

        best = min(choices[cid], key=key)
        _book(free, best, duration(best))
        out[cid] = best
    return out


def _book(free: dict[str, float], coalition: Coalition, cycles: int) -> None:
    start = max(free[r] for r in coalition)
    for r in coalition:
        free[r] = start + cycles


class Remaining:
    """What bounds the rest of the assembly: its longest chain or its amount of work."""

    def __init__(
        self,
        prereq: Mapping[str, tuple[str, ...]],
        priority: Mapping[str, tuple[Any, ...]],
        size: Callable[[str], int],
        model: ActionModel,
    ) -> None:
        self.tail = {c: -int(priority[c][0]) for c in prereq}  # chain_priority's first key
        # robot-cycles per task: its cycles times the robots of its smallest coalition
        self.work = {c: model.task_cycles(size(c) > 1) * size(c) for c in prereq}
        self.total = sum(self.work.values())

    def chain_bound(self, frontier: Iterable[str], installed: Iterable[str], robots: int) -> bool:
        """Whether the longest chain still ahead takes longer than the work left per robot."""
        chain = max((self.tail[c] for c in frontier), default=0)
        left = self.total - sum(self.work[c] for c in installed if c in self.work)
        return robots > 0 and chain * robots > left
