"""Faults during a co-lift, through the live loop, on both driver kinds (CANopen and UR).

A three-robot cell: cobot_1 and cobot_2 lift the bottom plate together, cobot_2 fails
mid-motion (its heartbeat stops / an EMCY or protective stop / its connection drops). In
each case: cobot_2's own driver event holds cobot_1 at once (a controlled stop, its grip
closed), nothing releases or carries the plate, the spare is not sent for it, both robots
stay out of the plan, the crew sees why, and the way out (lower it together) is refused
until cobot_2 has cleared; cobot_2 stopped by itself, as its own side (the twin, the
controller) records. The whole service SIGKILLed mid-motion is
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
from appliance.execution.safety.monitor import AcknowledgeRefused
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
    cell: Cell
    cycles: list[dict[str, Any]] = field(default_factory=list)

    @property
    def executor(self) -> Any:
        return self.loop.services.executor.executor

    def cycle(self) -> None:
        attend = getattr(self.cell, "attend", None)  # the crew's start-up acknowledgements
        if attend is not None:
            attend(self.loop)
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
                           VirtualLed()), cell)


@pytest.mark.parametrize("fault", FAULTS)
def test_a_fault_during_a_co_lift_holds_the_partner_gripping_and_nothing_moves_until_the_crew(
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
        pick = executor.tasks[TASK].ctx.targets["cobot_1"].pick
        assert math.dist(picked["cobot_1"].at, (pick.x, pick.y, pick.z)) < 0.005  # at the stock
        t0 = time.monotonic()
        cell.inject("cobot_2", fault)
        partner = executor.drivers["cobot_1"]
        # event-driven: cobot_2's own driver thread holds cobot_1; no loop cycle runs meanwhile
        assert wait_until(lambda: time.sleep(0.002), lambda: bool(partner.held),
                          cell.lost_within_s + 0.5), executor.drivers["cobot_2"].status()
        assert time.monotonic() - t0 <= cell.lost_within_s + 0.5
        assert "partner cobot_2" in partner.held
        assert wait_until(lambda: time.sleep(0.005), lambda: not cell.moving("cobot_1"), 2)
        for _ in range(12):  # the loop goes on; nothing may move the member
            run.cycle()
        assert "cobot_2" in run.cycles[-1]["unavailable"] and "cobot_1" in run.cycles[-1]["unavailable"]
        # no grip opened on either end, nobody else was sent for it, nobody travelled
        assert cell.grips("cobot_1")[-1] == picked["cobot_1"]
        assert cell.grips("cobot_2")[-1] == picked["cobot_2"]
        assert all(c["coalition"] != {"cobot_1", SPARE} for c in run.cycles)
        assert executor.busy()[SPARE] != TASK
        assert TASK in executor.frozen_members() and not executor.queues["cobot_1"].recovering()
        assert not cell.moving("cobot_1")
        # cobot_2 stopped by itself (its own side says so) and still holds its end
        stopped = lambda: not cell.moving("cobot_2") and bool(cell.stopped_why("cobot_2"))  # noqa: E731
        assert wait_until(run.cycle, stopped, cell.stops_within_s)
        # the crew sees why, and the way out is refused while cobot_2 has not cleared
        stops = {s["robot"]: s for s in run.loop.robots["stops"]}
        assert stops["cobot_1"]["component"] == TASK and "cobot_2" in stops["cobot_1"]["reason"], stops
        assert [h["component_id"] for h in run.loop.robots["held_members"]] == [TASK]
        with pytest.raises(AcknowledgeRefused, match="not cleared"):
            run.loop.acknowledge(TASK, "lower_together", "crew:test")
        with pytest.raises(AcknowledgeRefused):
            run.loop.acknowledge("cobot_1", "resume", "crew:test")
        run.cycle()
        assert not cell.moving("cobot_1") and cell.grips("cobot_1")[-1] == picked["cobot_1"]
    finally:
        run.loop.shutdown()
