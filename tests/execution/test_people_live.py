"""A rendered crew member comes to the table and leaves again, through the live loop.

The real stages of `framewright run` (sim camera, perception, agents, planner with each
robot's workspace, executor over virtual cobots): the camera's timeline puts a person at the
south edge, leaning in over cobot_1's way to the south stack, from frame ARRIVE to LEAVE.
Perception sees them above the frame; the planner keeps cobot_1 (south) out of its tasks
while they are there and lets cobot_2 (north) work on; cobot_1 resumes once they have left.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pytest

from appliance.config import AppConfig
from appliance.planning.settings import load_team
from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.service.runner import bind_world
from appliance.service.wiring import build_services
from appliance.state.store import Store
from tests.fixtures.reference_frame import provisional_design

ARRIVE, LEAVE = 4, 8  # frames; the first frames are learned as the scene, so they come later
HANDS = (100.0, 5.0)  # design inches: over the south edge, between cobot_1 and its stack
HOLD = 2  # cycles a region stays after the person is gone (execution.people.hold_cycles)
CYCLES = LEAVE + HOLD + 5


@dataclass
class Cycle:
    people: list[list[float]]
    waiting: dict[str, list[dict[str, Any]]]  # robot -> the plan's "waiting" entries for it
    starts: dict[str, list[str]] = field(default_factory=dict)  # robot -> tasks it began
    status: dict[str, Any] = field(default_factory=dict)  # the status page's robot list


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> list[Cycle]:  # type: ignore[no-untyped-def]
    tmp = tmp_path_factory.mktemp("people_live")
    visit = {"arrive": ARRIVE, "leave": LEAVE, "at_in": list(HANDS), "side": "south"}
    config = AppConfig.model_validate({
        "camera": {"type": "sim", "setting": "indoor", "seed": 1, "visits": [visit]},
        "team": load_team("homogeneous").model_dump(mode="json"),  # cobot_1 south, cobot_2 north
        # planning alone here: the speed-and-separation stop (which at its ISO/TS 15066
        # defaults stops both robots for a person this close) is tests/execution/test_separation.py
        "execution": {"people": {"hold_cycles": HOLD}, "safety": {"separation": {"enabled": False}}},
        "service": {"store": str(tmp / "fw.db"), "usb": {"enabled": False},
                    "sim_crew": {"enabled": False}}})
    design = provisional_design()
    store = Store(config.service.store)
    services = build_services(config, design, tmp)
    loop = ServiceLoop(config.service, store, services,
                       store.add_design(design.model_dump(mode="json"), "test"), VirtualLed())
    bind_world(loop)
    services.extra["world"].restore({"bottom_plate"})  # the crew laid the bottom plate
    drivers = services.executor.drivers
    record: list[Cycle] = []
    try:
        for _ in range(CYCLES):
            before = {n: len(d.history) for n, d in drivers.items()}
            loop.cycle()
            plan = loop.plan_json or {}
            record.append(Cycle(
                people=list(loop.people or []),
                waiting={r: [w for w in plan.get("waiting", []) if w["robot"] == r] for r in drivers
                         if any(w["robot"] == r for w in plan.get("waiting", []))},
                starts={n: [m.component_id for what, m in d.history[before[n]:]
                            if what == "start" and m.kind == "move"] for n, d in drivers.items()},
                status=loop.status()["robots"]["robots"]))
    finally:
        loop.shutdown()
    return record


def _seen(cycle_no: int) -> bool:
    """Cycle n (1-based) reads frame n - 1: whether the person is in that frame."""
    return ARRIVE <= cycle_no - 1 < LEAVE


def test_perception_sees_the_person_only_while_they_are_at_the_table(run) -> None:  # type: ignore[no-untyped-def]
    for n, cycle in enumerate(run, start=1):
        if not _seen(n):
            assert cycle.people == [], f"cycle {n}: nobody is there"
            continue
        assert any(b[0] - 6 <= HANDS[0] <= b[2] + 6 and b[1] <= HANDS[1] + 6 for b in cycle.people), (
            f"cycle {n}: the person's arms over the south edge, got {cycle.people}")


def test_the_person_keeps_only_the_robot_whose_workspace_they_are_in_from_its_tasks(run) -> None:  # type: ignore[no-untyped-def]
    first, last = ARRIVE + 1, LEAVE + HOLD  # cycles the person's region is in force
    for n in range(1, first):
        assert run[n - 1].waiting == {}, f"cycle {n}: before they came nobody waits"
    for n in range(first, last + 1):
        cycle = run[n - 1]
        south = cycle.waiting.get("cobot_1", [])
        assert south, f"cycle {n}: cobot_1 waits for the person"
        assert any(w["region"][0] <= HANDS[0] <= w["region"][2] for w in south), (
            f"cycle {n}: the region is where the person is")
        blocked = {c for w in south for c in w["components"]}
        north = {c for w in cycle.waiting.get("cobot_2", []) for c in w["components"]}
        assert north < blocked, f"cycle {n}: cobot_2 is kept from fewer tasks"
        shown = {c for w in cycle.status["cobot_1"]["waiting"] for c in w["components"]}
        assert shown == blocked, f"cycle {n}: the status page says what cobot_1 waits for"
        assert not blocked & set(cycle.starts["cobot_1"]), f"cycle {n}: cobot_1 began a blocked task"
    during = [c for n in range(first, last + 1) for c in run[n - 1].starts["cobot_2"]]
    assert during, "cobot_2 keeps working while the person stands at cobot_1's side"


def test_the_robot_resumes_after_the_person_has_left(run) -> None:  # type: ignore[no-untyped-def]
    after = run[LEAVE + HOLD:]
    assert all(c.waiting == {} for c in after), "nobody waits once the person has gone"
    assert any(c.starts["cobot_1"] for c in after[:3]), "cobot_1 takes work again"
