"""Coalitions never wait on each other in a cycle, whatever the plan and its updates."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from appliance.execution.executor import Executor
from appliance.execution.settings import ExecutionSettings
from appliance.execution.virtual import VirtualCobot
from appliance.planning.planner import Plan
from appliance.planning.settings import load_team

ROBOTS = ("cobot_1", "cobot_2", "cobot_3")


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


coalitions = st.sets(st.sampled_from(ROBOTS), min_size=1, max_size=3).map(frozenset)


@settings(max_examples=60, deadline=None)
@given(
    first=st.lists(coalitions, min_size=1, max_size=8),
    later=st.lists(coalitions, max_size=6),
    orders=st.randoms(use_true_random=False),
    add_at=st.integers(0, 12),
)
def test_every_task_finishes_for_random_coalitions_and_late_additions(first, later, orders, add_at) -> None:  # type: ignore[no-untyped-def]
    clock = Clock()
    executor = Executor({r: VirtualCobot(r, clock=clock) for r in ROBOTS})
    tasks = {f"t{i}": co for i, co in enumerate(first)}
    rank = list(range(len(first) + len(later)))
    orders.shuffle(rank)
    done: set[str] = set()

    def plan() -> Plan:
        todo = {c: co for c, co in tasks.items() if c not in done}
        return Plan(0, todo, {c: rank[int(c[1:])] for c in todo}, frozenset(todo))

    executor.update(plan())
    limit = 4 * (len(first) + len(later)) * 4 + 20
    for tick in range(limit):
        if tick == add_at:
            tasks.update({f"t{len(first) + i}": co for i, co in enumerate(later)})
        executor.update(plan())
        done |= {c.component_id for c in executor.tick().completed}
        clock.now += 1
        if len(done) == len(first) + len(later) and tick >= add_at:
            break
    assert done == set(tasks)


def test_executor_from_settings_opens_a_virtual_driver_per_robot() -> None:
    executor = Executor.from_settings(load_team("scalable"), ExecutionSettings())
    executor.connect()
    assert sorted(executor.drivers) == ["cobot_1", "cobot_2", "cobot_3"]
    assert all(d.health()["ok"] for d in executor.drivers.values())
    executor.close()
