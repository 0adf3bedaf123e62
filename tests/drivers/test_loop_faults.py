"""Faults during a co-lift, through the live loop, on both driver kinds (CANopen and UR).

A three-robot cell: cobot_1 and cobot_2 lift the bottom plate together, cobot_2 fails
mid-motion (its heartbeat stops / an EMCY or protective stop / its connection drops). In
each case: the box sees it in time, the failure is reported and the very next loop cycle's
plan gives the plate to cobot_1 + cobot_3 (the trees follow), the partner does not wait
but puts its end back where it picked it and retreats, and cobot_2 stopped by itself, as
its own side (the twin, the controller) records. The whole service SIGKILLed mid-motion is
tests/box/test_cobot_kill.py (real processes, make test-box).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from appliance.config import AppConfig
from appliance.execution.driver import RobotMode
from appliance.planning.settings import load_team
from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.state.store import Store
from tests.drivers.cells import FAULTS, CanopenCell, Cell, URCell, spawn_emulators, wait_until
from tests.fixtures.reference_frame import provisional_design
from tests.service.stages import build_test_services

TASK = "bottom_plate"
LIFTERS, SPARE = frozenset({"cobot_1", "cobot_2"}), "cobot_3"


@pytest.fixture(scope="module")
def emulators() -> Iterator[dict[str, Any]]:
    pytest.importorskip("rtde_control")
    emus = spawn_emulators()
    yield emus
    for emu in emus.values():
        emu.close()


@pytest.fixture(params=["canopen", "ur"])
def cell(request: pytest.FixtureRequest) -> Iterator[Cell]:
    made: Cell = CanopenCell() if request.param == "canopen" else URCell(
        request.getfixturevalue("emulators"))
    yield made
    made.close()


@dataclass
class Run:
    """The loop under test and, per cycle, what it reported and planned."""

    loop: ServiceLoop
    cycles: list[dict[str, Any]] = field(default_factory=list)

    @property
    def executor(self) -> Any:
        return self.loop.services.executor.executor

    def cycle(self) -> None:
        self.loop.cycle()
        plan = self.loop.plan
        self.cycles.append({"failures": list(self.loop.services.executor.failures),
                            "unavailable": self.executor.unavailable(),
                            "coalition": plan.assignments.get(TASK) if plan is not None else None})
        time.sleep(0.01)  # pacing (the service runs at loop_hz), not synchronisation

    def first(self, key: str) -> int:
        return next(i for i, c in enumerate(self.cycles) if c[key])


def _run(tmp_path: Any, cell: Cell) -> Run:
    config = AppConfig.model_validate({
        "service": {"store": str(tmp_path / "fw.db"), "usb": {"enabled": False},
                    "sim_crew": {"enabled": False}},
        "team": load_team("scalable").model_dump(), "execution": cell.execution.model_dump()})
    design = provisional_design()
    store = Store(config.service.store)
    version = store.add_design(design.model_dump(mode="json"), "test")
    return Run(ServiceLoop(config.service, store, build_test_services(config, design), version,
                           VirtualLed()))


@pytest.mark.parametrize("fault", FAULTS)
def test_a_fault_during_a_co_lift_frees_the_partner_and_the_plate_is_replanned_next_cycle(
    tmp_path: Any, cell: Cell, fault: str,
) -> None:
    run = _run(tmp_path, cell)
    executor = run.executor
    try:
        lifted = lambda: TASK in executor.tasks and executor.tasks[TASK].ctx.holding == LIFTERS  # noqa: E731
        assert wait_until(run.cycle, lifted, 30), (run.cycles[-1:], executor.why_unavailable(),
                                                   executor.ascii())
        # the lift barrier opened in that tick and both began Co-Install: catch cobot_2 moving
        wait_until(lambda: time.sleep(0.005), lambda: cell.moving("cobot_2"), 0.5)
        assert run.cycles[-1]["coalition"] == LIFTERS
        picked = {r: cell.grips(r)[-1] for r in LIFTERS}
        assert all(g.closed for g in picked.values())
        lift = executor.tasks[TASK].ctx
        pick = lift.targets["cobot_1"].pick
        assert math.dist(picked["cobot_1"].at, (pick.x, pick.y, pick.z)) < 0.005  # at the stock
        t0 = time.monotonic()
        cell.inject("cobot_2", fault)
        if fault != "stop":  # silent: lost within its bound (heartbeat periods / RTDE state age)
            driver = executor.drivers["cobot_2"]
            assert wait_until(run.cycle, lambda: driver.status().mode is RobotMode.LOST, 3)
            assert time.monotonic() - t0 <= cell.lost_within_s
        assert wait_until(run.cycle, lambda: "cobot_2" in run.cycles[-1]["unavailable"], 3)
        seen = run.first("unavailable")
        # reassigned within one cycle of the box seeing the fault, and the trees follow the plan
        assert wait_until(run.cycle, lambda: run.cycles[-1]["coalition"] != LIFTERS, 2)
        moved = next(i for i, c in enumerate(run.cycles) if c["coalition"] != LIFTERS)
        assert moved - seen <= 1, run.cycles[seen - 1:]
        assert run.cycles[moved]["coalition"] == {"cobot_1", SPARE}
        assert executor.tasks[TASK].ctx.coalition == {"cobot_1", SPARE}
        assert executor.busy()[SPARE] == TASK
        # the partner does not wait: first it lets go of its end where it was picked (the stock)
        # or, if it had already laid it at its place, there; then it retreats
        assert wait_until(run.cycle, lambda: not executor.queues["cobot_1"].recovering(), 15)
        after = [g for g in cell.grips("cobot_1") if g.t > picked["cobot_1"].t]
        assert after and not after[0].closed, after
        place = lift.targets["cobot_1"].place
        safe = [picked["cobot_1"].at] + [(place.x, place.y, place.z)] * ("cobot_1" in lift.placed)
        assert min(math.dist(after[0].at, at) for at in safe) < 0.005, (after[0], safe)
        # cobot_2 stopped by itself (its own side says so), still holds its end, owes its put-back
        stopped = lambda: not cell.moving("cobot_2") and bool(cell.stopped_why("cobot_2"))  # noqa: E731
        assert wait_until(run.cycle, stopped, 3)
        assert cell.grips("cobot_2")[-1] == picked["cobot_2"]  # not let go mid-air
        assert executor.queues["cobot_2"].recovering()
        assert "cobot_2" in run.cycles[-1]["unavailable"]
        assert run.loop.robots["robots"]["cobot_2"]["fault"]  # the crew sees why
    finally:
        run.loop.shutdown()
