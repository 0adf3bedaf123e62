"""CANopen faults through the executor: heartbeat stops, EMCY, cable pulled during a co-lift.

Checked on both sides: the partner does not wait, the member ends on the stock, the task
goes to another robot in the next plan, and the faulty robot itself stopped (its twin).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from appliance.execution.driver import MotionState, RobotMode
from appliance.execution.executor import Executor
from appliance.execution.settings import ExecutionSettings, LivenessSettings
from appliance.execution.targets import Targets, robot_bases
from appliance.planning.planner import Plan, Planner
from appliance.planning.settings import load_team
from appliance.state.events import DetectEvent
from drivers.cobots.canopen.twin import GRIP_OPEN
from tests.drivers.canopen_rig import CanopenRig
from tests.fixtures.reference_frame import provisional_design

ROBOTS = ("cobot_1", "cobot_2")


@pytest.fixture
def cell():
    rig = CanopenRig(ROBOTS, heartbeat_ms=150, speed_mps=6.0, box_timeout_ms=400, durations=1.0)
    design = provisional_design()
    team = load_team("homogeneous")
    targets = Targets(design, robot_bases(team, ExecutionSettings(), design))
    executor = Executor(rig.drivers, design, targets, liveness=LivenessSettings(sync_timeout=2.0))
    yield rig, executor, design, team
    rig.close()


def _tick_until(executor: Executor, predicate: Callable[[], bool], timeout_s: float) -> list:
    failures, end = [], time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < end, "timed out"
        failures += executor.tick().failures
        time.sleep(0.005)
    return failures


def _action(executor: Executor, robot: str) -> str | None:
    current = next(r for r in executor.snapshot()["robots"] if r["robot"] == robot)["current"]
    return current and current["action"]


def _coop(assign: str = "bottom_plate") -> Plan:
    return Plan(0, {assign: frozenset(ROBOTS)}, {assign: 0}, frozenset({assign}))


def _put_back_on_stock(rig: CanopenRig, robot: str) -> None:
    """The robot let go where it had picked the member (the stock), then went home empty."""
    motions = [e for e in rig.twins[robot].events if e["kind"] == "motion"]
    picks = [e["target"] for e in motions if e["grip"] == 1]
    opens = [e["target"] for e in motions if e["grip"] == 2]
    assert picks and opens, f"{robot} never picked or never let go"
    assert opens[-1] == pytest.approx(picks[-1], abs=1e-5)
    assert motions[-1]["grip"] == 0 and rig.twins[robot].gripper == GRIP_OPEN


def test_emcy_during_a_co_lift_stops_both_and_the_partner_puts_the_member_back(cell) -> None:
    rig, executor, _, _ = cell
    executor.update(_coop())
    _tick_until(executor, lambda: _action(executor, "cobot_2") == "Co-Install", 10)
    rig.twins["cobot_2"].inject("fault")
    failures = _tick_until(executor, lambda: not executor.queues["cobot_1"].recovering()
                           and bool(executor.recoveries), 10)
    assert len(failures) == 1 and "EMCY 0x5530" in failures[0].reason
    assert executor.recoveries == [("cobot_1", "bottom_plate"), ("cobot_2", "bottom_plate")]
    _put_back_on_stock(rig, "cobot_1")
    assert not rig.twins["cobot_2"].moving  # the faulted robot stopped (its own side)
    assert executor.unavailable() == ["cobot_2"]
    assert executor.queues["cobot_2"].recovering()  # waits for a reset, holding nothing new


def test_heartbeat_stopping_mid_task_makes_the_robot_lost_and_its_task_goes_to_the_other(cell) -> None:
    rig, executor, design, team = cell
    planner = Planner(design, team)
    installed = {"bottom_plate"}
    executor.update(planner.update(installed))
    _tick_until(executor, lambda: _action(executor, "cobot_1") in ("Move", "Pick"), 10)
    task = executor.busy()["cobot_1"]
    t0 = time.monotonic()
    rig.twins["cobot_1"].inject("lost")
    lost = lambda: rig.drivers["cobot_1"].status().mode is RobotMode.LOST  # noqa: E731
    assert rig.wait_for(lost, 2)
    # lost two heartbeat periods after the last heartbeat (the slack is the machine's scheduling)
    assert time.monotonic() - t0 <= 2 * rig.heartbeat_s + 0.2
    failures = []
    _tick_until(executor, lambda: bool(failures.extend(executor.tick().failures) or failures), 2)
    mine = [f for f in failures if f.component_id == task]
    assert mine and "heartbeat" in mine[0].reason
    plan = planner.update(installed, DetectEvent(robot_failures=tuple(failures)),
                          unavailable=executor.unavailable())
    assert plan.assignments[task] == frozenset({"cobot_2"})  # reassigned in the next plan
    executor.update(plan)
    assert task in {c for c, t in executor.tasks.items() if "cobot_2" in t.ctx.coalition}
    assert rig.wait_for(lambda: not rig.twins["cobot_1"].moving, 1.0)  # stopped on its own side
    assert any(e["kind"] == "stopped" for e in rig.twins["cobot_1"].events)


def test_cable_pulled_during_a_co_lift_the_partner_does_not_wait_and_puts_it_back(cell) -> None:
    rig, executor, _, _ = cell
    executor.update(_coop())
    _tick_until(executor, lambda: "cobot_1" in executor.tasks["bottom_plate"].ctx.holding, 10)
    rig.unplug("cobot_2")
    failures = _tick_until(executor, lambda: bool(executor.recoveries)
                           and not executor.queues["cobot_1"].recovering(), 10)
    assert len(failures) == 1 and "cobot_2" in failures[0].reason
    _put_back_on_stock(rig, "cobot_1")
    assert rig.drivers["cobot_2"].status().mode is RobotMode.LOST
    assert rig.wait_for(lambda: not rig.twins["cobot_2"].moving, 1.0)
    run = [m for m in rig.drivers["cobot_1"].motions.values() if m.motion.kind == "retreat"]
    assert run and run[-1].state is MotionState.SUCCEEDED
