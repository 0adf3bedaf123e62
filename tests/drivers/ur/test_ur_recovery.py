"""The recovery behaviour trees on two UR emulators: a co-lift whose partner's link drops."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from appliance.execution.settings import ExecutionSettings, LivenessSettings
from appliance.execution.targets import Targets, robot_bases
from appliance.planning.planner import Plan, Planner
from appliance.planning.settings import load_team
from appliance.state.events import DetectEvent
from tests.drivers.ur.rig import FAST, EmulatorProcess, spawn_emulator, wait_for
from tests.fixtures.reference_frame import provisional_design

pytest.importorskip("rtde_control")

ROBOTS = ("cobot_1", "cobot_2")
# Fast arms: the demo cell's targets are metres apart (the twins ignore reach).
LOOP = FAST.model_copy(update={"speed_l": 3.0, "accel_l": 15.0, "speed_j": 3.0, "accel_j": 15.0,
                               "grip_s": 0.2, "gripper_input": None})


@pytest.fixture(scope="module")
def emulators(emulator: EmulatorProcess) -> Iterator[dict[str, EmulatorProcess]]:
    emulator("reset")
    second = spawn_emulator("--powered", "--reach-any")
    yield {"cobot_1": emulator, "cobot_2": second}
    second.close()
    emulator("reset")


def _kinds(emu: EmulatorProcess) -> list[str]:
    return [e["what"] for e in emu("state")["events"]]


def test_a_dropped_link_in_a_co_lift_puts_the_member_back_and_frees_the_partner(
    emulators: dict[str, EmulatorProcess],
) -> None:
    from appliance.execution.executor import Executor
    from drivers.cobots.ur.driver import URCobot

    drivers = {r: URCobot(r, emulators[r].host, LOOP) for r in ROBOTS}
    for d in drivers.values():
        d.connect()
    try:
        design, team = provisional_design(), load_team("homogeneous")
        targets = Targets(design, robot_bases(team, ExecutionSettings(), design))
        executor = Executor(drivers, design, targets, time.monotonic, LivenessSettings(sync_timeout=3.0))
        executor.update(Plan(0, {"bottom_plate": frozenset(ROBOTS)}, {"bottom_plate": 0},
                             frozenset({"bottom_plate"}), replanned=True))
        failures: list = []

        def tick() -> bool:
            failures.extend(executor.tick().failures)
            return False

        # both grip the plate at the stock, then cobot_2's link goes (cable pulled for 3 s)
        gripped = wait_for(lambda: tick() or all(d.status().holding == "bottom_plate"
                                                 for d in drivers.values()), 8.0, 0.02)
        assert gripped, [(r, [e for e in emulators[r]("state")["events"] if e["what"] not in
                              ("movel", "movej", "stop", "digital output")]) for r in ROBOTS]
        emulators["cobot_2"]("drop 3")
        assert wait_for(lambda: tick() or bool(failures), 3.0, 0.02)
        assert failures[0].component_id == "bottom_plate"
        assert executor.unavailable() == ["cobot_2"]
        assert executor.why_unavailable()["cobot_2"].startswith("lost")
        # the partner does not wait: it lets go of the member at a safe place and retreats
        assert wait_for(lambda: tick() or not executor.queues["cobot_1"].recovering(), 8.0, 0.02)
        assert drivers["cobot_1"].status().holding is None
        assert drivers["cobot_1"].status().available
        assert emulators["cobot_1"]("state")["tool_out"][0] == 0  # gripper open
        # the robot whose link dropped was stopped by its own controller (the box's watchdog)
        assert wait_for(lambda: "watchdog" in _kinds(emulators["cobot_2"]), 2.0)
        assert not emulators["cobot_2"]("state")["moving"]
        # the next plan gives the lost robot's work to the other one
        planner = Planner(design, team)
        planner.update({"bottom_plate"})
        plan = planner.update({"bottom_plate"}, DetectEvent(robot_failures=tuple(failures)),
                              unavailable=executor.unavailable())
        assert plan.assignments and all(r == frozenset({"cobot_1"}) for r in plan.assignments.values())
    finally:
        for d in drivers.values():
            d.close()
