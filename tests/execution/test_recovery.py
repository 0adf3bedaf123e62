"""No robot waits forever holding a member: sync timeouts, recovery before new work, reassignment."""

from __future__ import annotations

import pytest

from appliance.execution.executor import Executor
from appliance.execution.settings import ActionDurations, ExecutionSettings, LivenessSettings
from appliance.execution.targets import Targets, robot_bases
from appliance.execution.virtual import VirtualCobot
from appliance.planning.planner import Plan, Planner
from appliance.planning.settings import load_team
from appliance.state.events import DetectEvent
from tests.fixtures.reference_frame import provisional_design

ROBOTS = ("cobot_1", "cobot_2")


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _rig(sync_timeout: float = 3.0, factor: float = 3.0):
    clock = Clock()
    design = provisional_design()
    team = load_team("homogeneous")
    drivers = {r: VirtualCobot(r, ActionDurations(), clock=clock) for r in ROBOTS}
    for d in drivers.values():
        d.timeout_factor = factor
    targets = Targets(design, robot_bases(team, ExecutionSettings(), design))
    executor = Executor(drivers, design, targets, clock, LivenessSettings(sync_timeout=sync_timeout))
    return executor, drivers, clock, design, team


def _plan(assign: dict[str, set[str]], t: int = 0) -> Plan:
    return Plan(t, {c: frozenset(r) for c, r in assign.items()}, {c: i for i, c in enumerate(assign)},
                frozenset(assign), replanned=True)


def _kinds(driver: VirtualCobot) -> list[str]:
    return [m.kind for w, m in driver.history if w == "start"]


def test_a_partner_that_never_lifts_times_out_and_the_coalition_holds_for_the_crew() -> None:
    executor, drivers, clock, _, _ = _rig(sync_timeout=3.0, factor=100.0)
    drivers["cobot_2"].stall_next.add("co_pick")  # its pick never finishes
    executor.update(_plan({"bottom_plate": {"cobot_1", "cobot_2"}}))
    failures = []
    for _ in range(12):
        failures += executor.tick().failures
        clock.now += 1
    assert len(failures) == 1 and "sync timeout: cobot_2" in failures[0].reason
    # nobody lets go or travels: cobot_1 still grips its end at the stock, both are held
    assert _kinds(drivers["cobot_1"]) == ["move", "co_pick"]
    assert drivers["cobot_1"].holding == "bottom_plate"
    assert drivers["cobot_1"].held and drivers["cobot_2"].held
    assert executor.frozen_members() == {"bottom_plate"}
    assert set(executor.unavailable()) == set(ROBOTS)
    assert executor.queues["cobot_1"].recovering() is False


def test_recovery_runs_before_the_robot_takes_new_work() -> None:
    executor, drivers, clock, _, _ = _rig()
    executor.update(_plan({"stud_1": {"cobot_1"}, "stud_2": {"cobot_1"}}))
    for _ in range(3):  # move, pick done, install running: it holds stud_1
        executor.tick()
        clock.now += 1
    assert drivers["cobot_1"].holding == "stud_1"
    executor.update(_plan({"stud_2": {"cobot_1"}}, 1))  # stud_1 cancelled (a person installed it)
    for _ in range(6):
        executor.tick()
        clock.now += 1
    assert _kinds(drivers["cobot_1"])[:7] == ["move", "pick", "install", "put_back", "retreat",
                                              "move", "pick"]
    assert executor.snapshot()["robots"][0]["state"] in ("busy", "idle")


def _co_installing(executor, drivers, clock) -> None:
    executor.update(_plan({"bottom_plate": {"cobot_1", "cobot_2"}}))
    for driver in drivers.values():
        driver.timeout_factor = 100.0
        driver.stall_next.add("co_install")  # still carrying when the fault comes
    for _ in range(3):  # move, co_pick; the lift barrier opens; co_install starts
        executor.tick()
        clock.now += 1
    assert drivers["cobot_1"].moving() and drivers["cobot_2"].moving()


def test_a_partner_fault_mid_co_lift_holds_the_partner_from_the_drivers_event_not_the_tick() -> None:
    executor, drivers, clock, _, _ = _rig()
    _co_installing(executor, drivers, clock)
    drivers["cobot_2"].inject("fault")
    # no tick yet: the fault's own status event held cobot_1 (stopped, grip closed)
    assert drivers["cobot_1"].held and "partner cobot_2" in drivers["cobot_1"].held
    assert not drivers["cobot_1"].moving() and drivers["cobot_1"].holding == "bottom_plate"
    assert executor.safety.halt_latencies and executor.safety.halt_latencies[0] < 0.1
    failures = []
    for _ in range(4):
        failures += executor.tick().failures
        clock.now += 1
    assert len(failures) == 1 and "fault" in failures[0].reason and "held" in failures[0].reason
    assert _kinds(drivers["cobot_1"]) == ["move", "co_pick", "co_install"]  # no release, no travel
    assert drivers["cobot_1"].holding == "bottom_plate"
    assert set(executor.unavailable()) == set(ROBOTS)
    assert executor.why_unavailable()["cobot_2"].startswith("fault")
    stops = {s["robot"]: s for s in executor.safety.stopped()}
    assert stops["cobot_1"]["kind"] == "partner" and stops["cobot_1"]["component"] == "bottom_plate"
    assert stops["cobot_2"]["kind"] == "fault"
    # a plan that gives the member to someone else changes nothing: it is held
    executor.update(_plan({"bottom_plate": {"cobot_1"}}, 1))
    executor.tick()
    assert _kinds(drivers["cobot_1"]) == ["move", "co_pick", "co_install"]


def test_the_crew_lowers_a_held_member_together_only_after_the_fault_cleared() -> None:
    from appliance.execution.safety.monitor import AcknowledgeRefused

    executor, drivers, clock, _, _ = _rig()
    _co_installing(executor, drivers, clock)
    drivers["cobot_2"].inject("fault")
    executor.tick()
    with pytest.raises(AcknowledgeRefused, match="cobot_2 fault"):
        executor.resolve("bottom_plate", "lower_together", "crew:anna")
    with pytest.raises(AcknowledgeRefused, match="lower it together"):
        executor.safety.acknowledge("cobot_1", "resume", "crew:anna")
    for _ in range(3):
        executor.tick()
        clock.now += 1
    assert _kinds(drivers["cobot_1"]) == ["move", "co_pick", "co_install"]  # still held
    executor.safety.acknowledge("cobot_2", "reset_fault", "crew:anna")
    assert drivers["cobot_2"].status().available and drivers["cobot_2"].held  # cleared, still held
    executor.resolve("bottom_plate", "lower_together", "crew:anna")
    for _ in range(12):
        executor.tick()
        clock.now += 1
    for robot in ROBOTS:
        starts = [m for w, m in drivers[robot].history if w == "start"][3:]
        assert [m.kind for m in starts] == ["put_back", "release", "retreat"], starts
        assert drivers[robot].holding is None and not drivers[robot].held
    one = [m for w, m in drivers["cobot_1"].history if w == "start"][3:]
    two = [m for w, m in drivers["cobot_2"].history if w == "start"][3:]
    assert [m.duration_s for m in one] == [m.duration_s for m in two]  # one shared time base
    assert executor.frozen_members() == set() and executor.unavailable() == []
    assert [(a.robot, a.action, a.who) for a in executor.safety.acknowledgements][-2:] == [
        ("cobot_1", "lower_together", "crew:anna"), ("cobot_2", "lower_together", "crew:anna")]


def test_member_taken_by_the_crew_opens_every_gripper_where_it_is() -> None:
    executor, drivers, clock, _, _ = _rig()
    _co_installing(executor, drivers, clock)
    drivers["cobot_2"].inject("protective_stop")
    executor.tick()
    executor.safety.acknowledge("cobot_2", "unlock_protective_stop", "crew:ben")
    executor.resolve("bottom_plate", "member_taken", "crew:ben")
    for _ in range(8):
        executor.tick()
        clock.now += 1
    for robot in ROBOTS:
        starts = [m for w, m in drivers[robot].history if w == "start"][3:]
        assert [(m.kind, m.in_place) for m in starts] == [("release", True), ("retreat", True)]
        assert drivers[robot].holding is None


def test_a_faulted_robot_loses_its_task_to_the_partner_in_the_next_cycle() -> None:
    executor, drivers, clock, design, team = _rig()
    planner = Planner(design, team)
    installed = {"bottom_plate"}
    executor.update(planner.update(installed))
    executor.tick()
    clock.now += 1
    task = executor.busy()["cobot_1"]
    assert task is not None
    drivers["cobot_1"].inject("fault")
    report = executor.tick()  # the motion fails with the fault
    clock.now += 1
    assert [f.component_id for f in report.failures] == [task]
    plan = planner.update(installed, DetectEvent(robot_failures=tuple(report.failures)),
                          unavailable=executor.unavailable())
    assert plan.assignments[task] == frozenset({"cobot_2"})
    executor.update(plan)
    executor.tick()
    assert task in {executor.busy()["cobot_2"]} | {c for c, t in executor.tasks.items()
                                                    if "cobot_2" in t.ctx.coalition}
    assert executor.busy()["cobot_1"] is None


def test_after_a_restart_a_robot_still_holding_its_member_puts_it_back_before_new_work() -> None:
    executor, drivers, clock, design, team = _rig()
    drivers["cobot_1"].holding = "member"  # the gripper reads closed; the new box cannot name it
    drivers["cobot_2"].holding = "member"  # holds something the stored plan does not explain
    adopted = executor.adopt({"stud_1": ["cobot_1"], "bottom_plate": ["cobot_1", "cobot_2"],
                              "stud_2": ["cobot_2"], "stud_3": ["cobot_2"]})
    assert adopted == []  # two candidate members each: neither is guessed
    executor.adopt({"stud_1": ["cobot_1"]})
    assert executor.queues["cobot_1"].recovering() and not executor.queues["cobot_2"].recovering()
    executor.update(Planner(design, team).update({"bottom_plate"}))  # the first plan after it
    for _ in range(4):
        executor.tick()
        clock.now += 1
    kinds = _kinds(drivers["cobot_1"])
    assert kinds[:2] == ["put_back", "retreat"] and "pick" in kinds[2:]  # then new work
    put_back = next(m for w, m in drivers["cobot_1"].history if w == "start" and m.kind == "put_back")
    assert put_back.component_id == "stud_1" and put_back.grip == "open"
    assert put_back.target == executor.targets.for_task("stud_1", ["cobot_1"])["cobot_1"].pick
