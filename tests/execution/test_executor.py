"""Behaviour trees from plans: sequences, sync, subtree reuse, halting, failures, display."""

from __future__ import annotations

import json

from appliance.execution.executor import Executor
from appliance.execution.settings import ActionDurations
from appliance.execution.virtual import VirtualCobot
from appliance.planning.planner import Plan, Planner
from appliance.planning.settings import load_team
from appliance.state.events import DetectEvent
from tests.fixtures.reference_frame import provisional_design


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _setup(robots: tuple[str, ...] = ("cobot_1", "cobot_2"), duration: float = 1.0) -> tuple[Executor, dict[str, VirtualCobot], Clock]:
    clock = Clock()
    durations = ActionDurations(move=duration, pick=duration, install=duration, co_pick=duration, co_install=duration)
    drivers = {r: VirtualCobot(r, durations, clock=clock) for r in robots}
    return Executor(drivers, provisional_design()), drivers, clock


def _plan(assign: dict[str, set[str]], replanned: bool = False) -> Plan:
    return Plan(
        0,
        {c: frozenset(r) for c, r in assign.items()},
        {c: i for i, c in enumerate(assign)},
        frozenset(assign),
        replanned=replanned,
    )


def _run(executor: Executor, clock: Clock, ticks: int) -> list:
    done = []
    for _ in range(ticks):
        report = executor.tick()
        done.extend(report.completed)
        clock.now += 1
    return done


def test_single_robot_task_runs_move_pick_install_in_order() -> None:
    executor, drivers, clock = _setup()
    executor.update(_plan({"stud_1": {"cobot_1"}}))
    done = _run(executor, clock, 4)
    kinds = [m.kind for what, m in drivers["cobot_1"].history if what == "start"]
    assert kinds == ["move", "pick", "install"]
    assert [(c.component_id, c.robots) for c in done] == [("stud_1", ("cobot_1",))]


def test_cooperative_task_waits_at_sync_and_co_installs_together() -> None:
    executor, drivers, clock = _setup()
    executor.update(_plan({"stud_2": {"cobot_2"}, "bottom_plate": {"cobot_1", "cobot_2"}}))
    start_tick: dict[str, float] = {}
    for _ in range(12):
        executor.tick()
        for robot, driver in drivers.items():
            for what, motion in driver.history:
                if what == "start" and motion.kind == "co_install":
                    start_tick.setdefault(robot, clock.now)
        clock.now += 1
    assert start_tick["cobot_1"] == start_tick["cobot_2"]
    first = [m.kind for w, m in drivers["cobot_1"].history if w == "start"]
    assert first == ["move", "co_pick", "co_install", "release"]


def test_plan_update_keeps_unchanged_subtrees_as_the_same_objects() -> None:
    executor, _, clock = _setup()
    executor.update(_plan({"stud_1": {"cobot_1"}, "stud_2": {"cobot_2"}}))
    _run(executor, clock, 1)
    kept = executor.tasks["stud_2"].branches["cobot_2"]
    report = executor.update(_plan({"stud_2": {"cobot_2"}, "stud_1": {"cobot_2"}, "stud_3": {"cobot_1"}}))
    assert executor.tasks["stud_2"].branches["cobot_2"] is kept
    assert report.cancelled == ["stud_1"] and sorted(report.built) == ["stud_1", "stud_3"]


def test_cancelled_task_stops_its_running_action_on_the_cobot() -> None:
    executor, drivers, clock = _setup(duration=2.0)
    executor.update(_plan({"stud_1": {"cobot_1"}}))
    _run(executor, clock, 3)  # Move done, Pick running
    executor.update(_plan({}))
    cancels = [m.kind for w, m in drivers["cobot_1"].history if w == "cancel"]
    assert cancels == ["pick"]
    assert drivers["cobot_1"].health()["running"] == 0
    # the grasp was cut short at the stock: all that is left is letting go there and retreating
    (recovery,) = executor.queues["cobot_1"].children
    assert [c.motion.kind for c in recovery.children] == ["release", "retreat"]


def test_failed_action_is_reported_and_retried_after_the_plan_update() -> None:
    executor, drivers, clock = _setup()
    drivers["cobot_1"].fail_next.add("pick")
    executor.update(_plan({"stud_1": {"cobot_1"}}))
    failures = []
    for _ in range(3):
        failures.extend(executor.tick().failures)
        clock.now += 1
    assert [f.component_id for f in failures] == ["stud_1"]
    assert "Pick" in failures[0].reason
    report = executor.update(_plan({"stud_1": {"cobot_1"}}, replanned=True))
    assert report.retried == ["stud_1"]
    assert [c.component_id for c in _run(executor, clock, 4)] == ["stud_1"]


def test_partner_failure_aborts_the_whole_cooperative_task() -> None:
    executor, drivers, clock = _setup()
    drivers["cobot_2"].fail_next.add("co_pick")
    executor.update(_plan({"bottom_plate": {"cobot_1", "cobot_2"}}))
    failures = []
    for _ in range(5):
        failures.extend(executor.tick().failures)
        clock.now += 1
    assert len(failures) == 1 and failures[0].robots == ("cobot_1", "cobot_2")
    # cobot_1 holds its end at the stock: the whole coalition holds for the crew
    assert "bottom_plate" in executor.frozen and "bottom_plate" not in executor.tasks
    assert drivers["cobot_1"].held and drivers["cobot_2"].held
    assert [m.kind for w, m in drivers["cobot_1"].history if w == "start"] == ["move", "co_pick"]


def test_snapshot_is_json_with_documented_fields_and_ascii_names_actions() -> None:
    executor, _, clock = _setup()
    executor.update(_plan({"bottom_plate": {"cobot_1", "cobot_2"}, "stud_1": {"cobot_1"}}))
    _run(executor, clock, 3)
    snap = json.loads(json.dumps(executor.snapshot()))
    assert snap["schema"] == "framewright.execution/1"
    states = {r["robot"]: r["state"] for r in snap["robots"]}
    assert set(states.values()) <= {"busy", "waiting", "idle"}
    task = snap["robots"][0]["tasks"][0]
    assert task["cooperative"] and [a["name"] for a in task["actions"]] == ["Move", "Co-Pick", "Sync", "Co-Install", "Placed", "Release"]
    text = executor.ascii()
    assert "co-install bottom_plate" in text and "Co-Pick" in text


def test_planner_and_executor_build_the_reference_frame_without_people() -> None:
    design = provisional_design()
    planner = Planner(design, load_team("homogeneous"))
    executor, _, clock = _setup()
    installed: set[str] = set()
    for _ in range(200):
        if len(installed) == len(design.components):
            break
        executor.update(planner.update(installed))
        installed |= {c.component_id for c in executor.tick().completed}
        clock.now += 1
    assert installed == set(design.ids())


def test_human_install_cancels_only_that_task() -> None:
    design = provisional_design()
    planner = Planner(design, load_team("homogeneous"))
    executor, drivers, clock = _setup(duration=2.0)
    executor.update(planner.update({"bottom_plate"}))
    _run(executor, clock, 1)
    busy = executor.busy()
    taken = busy["cobot_1"]
    assert taken is not None
    other = executor.tasks[busy["cobot_2"]].branches["cobot_2"]
    plan = planner.update({"bottom_plate", taken}, DetectEvent(human_installs=frozenset({taken})))
    executor.update(plan)
    assert taken not in executor.tasks
    assert executor.tasks[busy["cobot_2"]].branches["cobot_2"] is other
    assert [m.component_id for w, m in drivers["cobot_1"].history if w == "cancel"] == [taken]


def test_robot_out_of_service_loses_its_tasks_to_the_others() -> None:
    design = provisional_design()
    planner = Planner(design, load_team("homogeneous"))
    executor, drivers, clock = _setup(duration=2.0)
    for driver in drivers.values():
        driver.connect()
    executor.update(planner.update({"bottom_plate"}))
    _run(executor, clock, 1)
    drivers["cobot_1"].close()
    assert executor.unavailable() == ["cobot_1"]
    plan = planner.update({"bottom_plate"}, DetectEvent(robot_failures=()), unavailable=executor.unavailable())
    executor.update(plan)
    assert all(co == {"cobot_2"} for co in plan.assignments.values())
    assert executor.queues["cobot_1"].children == []
    assert any(w == "cancel" for w, _ in drivers["cobot_1"].history)


def test_finished_task_is_not_redone_while_the_state_catches_up() -> None:
    executor, drivers, clock = _setup()
    plan = _plan({"stud_1": {"cobot_1"}}, replanned=True)
    executor.update(plan)
    assert [c.component_id for c in _run(executor, clock, 4)] == ["stud_1"]
    for _ in range(3):  # the same plan again: perception has not seen the install yet
        executor.update(plan)
        _run(executor, clock, 1)
    starts = [m.kind for w, m in drivers["cobot_1"].history if w == "start"]
    assert starts == ["move", "pick", "install"]
    later = Plan(5, plan.assignments, plan.order, plan.frontier, replanned=True)  # e.g. removed again
    assert executor.update(later).built == ["stud_1"]
