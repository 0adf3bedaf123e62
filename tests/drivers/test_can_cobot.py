"""The CAN cobot driver against a virtual cobot node on python-can's virtual bus."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator

import pytest

from appliance.execution.driver import (
    CobotDriver,
    CobotTimeoutError,
    Motion,
    MotionState,
    open_driver,
)
from appliance.execution.executor import Executor
from appliance.execution.settings import ActionDurations, CanSettings, ExecutionSettings
from appliance.execution.virtual import VirtualCobot
from appliance.planning.planner import Plan
from appliance.planning.settings import RobotSettings
from drivers.cobots import can_protocol as p
from drivers.cobots.can_cobot import CanCobot
from drivers.cobots.virtual_node import VirtualCobotNode
from tests.fixtures.reference_frame import provisional_design


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def can_settings() -> CanSettings:
    return CanSettings(interface="virtual", channel=f"test-{uuid.uuid4().hex}", reply_timeout_s=5.0)


@pytest.fixture
def rig(can_settings: CanSettings) -> Iterator[tuple[CanCobot, VirtualCobotNode, Clock]]:
    clock = Clock()
    node = VirtualCobotNode(3, can_settings, ActionDurations(), clock)
    driver = CanCobot("cobot_3", 3, can_settings, clock)
    node.start()
    driver.connect(timeout_s=5.0)
    node.stop_serving()  # from here on the test steps the node itself, deterministically
    yield driver, node, clock
    driver.close()
    node.stop()


def test_protocol_frames_round_trip_and_reject_garbage() -> None:
    cmd = p.Command(p.START, 7, "co_install", 120.5, 48.3, 1)
    assert p.decode_command(p.encode_command(cmd)) == cmd
    status = p.Status(p.STATUS, 7, p.FAILED, p.ERROR_MOTION)
    assert p.decode_status(p.encode_status(status)) == status
    with pytest.raises(ValueError):
        p.decode_command(bytes([0x7F, 0, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError):
        p.decode_status(b"\x10\x01")


def test_connect_waits_for_the_heartbeat_and_times_out_without_a_node(can_settings: CanSettings) -> None:
    lonely = CanCobot("cobot_9", 9, can_settings)
    with pytest.raises(CobotTimeoutError):
        lonely.connect(timeout_s=0.05)
    lonely.close()


def test_motion_runs_then_succeeds_over_the_bus(rig) -> None:  # type: ignore[no-untyped-def]
    driver, node, clock = rig
    handle = driver.start(Motion("move", "stud_1", (24.0, 48.0)))
    node.process()
    assert driver.poll(handle).state is MotionState.RUNNING
    assert node.received[-1].kind == "move" and node.received[-1].x_in == 24.0
    clock.now += 1.0
    node.process()
    assert driver.poll(handle).state is MotionState.SUCCEEDED


def test_cancel_is_sent_and_confirmed(rig) -> None:  # type: ignore[no-untyped-def]
    driver, node, clock = rig
    handle = driver.start(Motion("pick", "stud_1"))
    node.process()
    driver.cancel(handle)
    node.process()
    assert driver.poll(handle).state is MotionState.CANCELLED
    assert [what for what, _ in node.engine.history] == ["start", "cancel"]


def test_failed_motion_carries_the_nodes_reason(rig) -> None:  # type: ignore[no-untyped-def]
    driver, node, clock = rig
    node.engine.fail_next.add("install")
    handle = driver.start(Motion("install", "stud_1"))
    node.process()
    clock.now += 1.0
    node.process()
    status = driver.poll(handle)
    assert status.state is MotionState.FAILED and status.reason == "motion failed"


def test_silent_node_fails_the_motion_after_the_reply_timeout(rig) -> None:  # type: ignore[no-untyped-def]
    driver, node, clock = rig
    node.silent = True
    handle = driver.start(Motion("move", "stud_1"))
    node.process()
    assert driver.poll(handle).state is MotionState.RUNNING
    clock.now += 6.0
    status = driver.poll(handle)
    assert status.state is MotionState.FAILED and "no acknowledgement" in status.reason


def test_open_driver_loads_the_can_driver_by_name(can_settings: CanSettings) -> None:
    settings = ExecutionSettings(driver="can", can=can_settings)
    driver = open_driver(RobotSettings(name="cobot_1", payload_kg=11, can_node_id=1), settings)
    assert isinstance(driver, CanCobot) and driver.node_id == 1


def _virtual_rig() -> tuple[dict[str, CobotDriver], Callable[[], None], Clock, list]:
    clock = Clock()
    drivers: dict[str, CobotDriver] = {n: VirtualCobot(n, clock=clock) for n in ("cobot_1", "cobot_2")}
    return drivers, lambda: None, clock, []


def _can_rig(settings: CanSettings) -> tuple[dict[str, CobotDriver], Callable[[], None], Clock, list]:
    clock = Clock()
    nodes = [VirtualCobotNode(k, settings, ActionDurations(), clock) for k in (1, 2)]
    drivers: dict[str, CobotDriver] = {}
    for k, node in zip((1, 2), nodes, strict=True):
        driver = CanCobot(f"cobot_{k}", k, settings, clock)
        node.start()
        driver.connect(timeout_s=5.0)
        node.stop_serving()
        drivers[driver.name] = driver

    def step() -> None:
        for node in nodes:
            node.process()

    return drivers, step, clock, nodes


@pytest.mark.parametrize("kind", ["virtual", "can"])
def test_executor_builds_a_cooperative_and_a_single_task_through_any_driver(kind: str, can_settings: CanSettings) -> None:
    drivers, step, clock, nodes = _virtual_rig() if kind == "virtual" else _can_rig(can_settings)
    executor = Executor(drivers, provisional_design())
    plan = Plan(0, {"bottom_plate": frozenset({"cobot_1", "cobot_2"}), "stud_1": frozenset({"cobot_2"})},
                {"bottom_plate": 0, "stud_1": 1}, frozenset({"bottom_plate", "stud_1"}))
    executor.update(plan)
    done: list[tuple[str, tuple[str, ...]]] = []
    for _ in range(40):
        done += [(c.component_id, c.robots) for c in executor.tick().completed]
        step()
        clock.now += 1.0
        if len(done) == 2:
            break
    assert done == [("bottom_plate", ("cobot_1", "cobot_2")), ("stud_1", ("cobot_2",))]
    for node in nodes:
        node.stop()
    for driver in drivers.values():
        driver.close()
