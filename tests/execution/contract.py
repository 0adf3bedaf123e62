"""The cobot driver contract, written once; every driver runs it by subclassing `CobotContract`.

A subclass provides `make_rig()` returning a `Rig`: the driver under test, connected, plus
the far side of the link (the robot, a slave-node twin or a controller emulator) so the
tests can check what the robot itself saw and make it fail the way real ones do.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import Protocol

import pytest

from appliance.execution.driver import (
    CobotDriver,
    CobotError,
    CobotFaultError,
    CobotHeldError,
    CobotLostError,
    CobotProtectiveStopError,
    Motion,
    MotionState,
    RobotMode,
    RobotStatus,
)
from appliance.execution.poses import TOOL_DOWN, Pose


class Rig(Protocol):
    """A connected driver and the robot on the other side."""

    driver: CobotDriver
    heartbeat_s: float  # the robot's heartbeat / keep-alive period (virtual: clock units)

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Let time pass (real or simulated) until predicate() or the timeout."""

    def inject(self, kind: str) -> None:
        """Make the robot fail: fault, protective_stop, lost (stops its heartbeat)."""

    def peer_moving(self) -> bool:
        """Whether the robot itself is executing a motion."""

    def peer_target(self) -> list[float] | None:
        """The last target the robot received, [x, y, z, roll, pitch, yaw] in its base frame."""

    def close(self) -> None:
        """Tear the robot side down."""


TARGET = Pose(0.45, -0.12, 0.30, TOOL_DOWN, 0.0, math.radians(30), frame="r")
ELSEWHERE = Pose(0.30, 0.20, 0.40, TOOL_DOWN, 0.0, 0.0, frame="r")  # far from TARGET


def _running(rig: Rig, handle: int) -> bool:
    return rig.driver.poll(handle).state is MotionState.RUNNING


class CobotContract:
    """Behaviour every cobot driver guarantees (see CobotDriver's docstring)."""

    #: how long (rig time) a motion of the rig's robot may take before a test gives up
    motion_s = 5.0

    def make_rig(self) -> Rig:
        """A connected driver and its robot (subclasses implement)."""
        raise NotImplementedError

    @pytest.fixture
    def rig(self) -> Iterator[Rig]:
        rig = self.make_rig()
        try:
            yield rig
        finally:
            rig.driver.close()
            rig.close()

    def test_connect_makes_the_robot_ready(self, rig: Rig) -> None:
        status = rig.driver.status()
        assert status.mode is RobotMode.READY and status.available and status.error is None
        assert rig.driver.health()["ok"] is True

    def test_motion_runs_then_succeeds_and_poll_never_blocks(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        t0 = time.perf_counter()
        state = rig.driver.poll(handle).state
        # it did not wait for the motion (seconds long): a generous bound, as a loaded machine
        # may take a scheduling slice or two to run even a call that does not block
        assert time.perf_counter() - t0 < 0.5
        assert state is MotionState.RUNNING
        assert rig.wait_for(lambda: not _running(rig, handle), self.motion_s)
        assert rig.driver.poll(handle).state is MotionState.SUCCEEDED, rig.driver.poll(handle)

    def test_the_robot_receives_the_target_in_its_base_frame(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(lambda: rig.peer_target() is not None, self.motion_s)
        got = rig.peer_target()
        assert got is not None
        assert got[:3] == pytest.approx(TARGET.as_list()[:3], abs=1e-3)
        assert Pose.from_list(got).rotation() == pytest.approx(TARGET.rotation(), abs=1e-3)
        rig.wait_for(lambda: not _running(rig, handle), self.motion_s)

    def test_pick_closes_the_gripper_and_install_opens_it(self, rig: Rig) -> None:
        pick = rig.driver.start(Motion("pick", "stud_1", TARGET, 0.05))
        assert rig.wait_for(lambda: not _running(rig, pick), self.motion_s)
        assert rig.driver.poll(pick).state is MotionState.SUCCEEDED, rig.driver.poll(pick)
        assert rig.driver.status().holding == "stud_1"
        place = rig.driver.start(Motion("install", "stud_1", TARGET.raised(0.01), 0.05))
        assert rig.wait_for(lambda: not _running(rig, place), self.motion_s)
        assert rig.driver.status().holding is None

    def test_cancel_stops_the_robot(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.driver.cancel(handle)
        assert rig.wait_for(lambda: not rig.peer_moving(), self.motion_s)
        assert rig.driver.poll(handle).state is MotionState.CANCELLED
        rig.driver.cancel(handle)  # twice is a no-op
        assert rig.driver.status().available

    def test_halt_stops_every_motion_and_the_robot_stays_ready(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.driver.halt()
        assert rig.wait_for(lambda: not rig.peer_moving(), self.motion_s)
        assert rig.driver.poll(handle).state is not MotionState.RUNNING
        assert rig.driver.status().available
        again = rig.driver.start(Motion("move", "stud_1", TARGET.raised(0.02)))
        assert rig.wait_for(lambda: not _running(rig, again), self.motion_s)
        assert rig.driver.poll(again).state is MotionState.SUCCEEDED, rig.driver.poll(again)

    def test_a_fault_fails_the_motion_with_a_typed_error_until_reset(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.inject("fault")
        assert rig.wait_for(lambda: not _running(rig, handle), self.motion_s)
        status = rig.driver.poll(handle)
        assert status.state is MotionState.FAILED
        assert isinstance(status.error, CobotFaultError) and status.error.robot == rig.driver.name
        robot = rig.driver.status()
        assert robot.mode is RobotMode.FAULT and not robot.available
        assert rig.driver.health()["ok"] is False
        with pytest.raises(CobotError):
            rig.driver.start(Motion("move", "stud_1", TARGET))
        # a drive's fault reaction decelerates on its quick-stop ramp (CiA 402 6085h): the robot
        # comes to rest by itself, and nothing the box refused set it going again
        assert rig.wait_for(lambda: not rig.peer_moving(), self.motion_s)
        rig.driver.acknowledge("reset_fault", "contract test")
        assert rig.wait_for(lambda: rig.driver.status().available, self.motion_s)

    def test_a_protective_stop_is_its_own_error(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.inject("protective_stop")
        assert rig.wait_for(lambda: not _running(rig, handle), self.motion_s)
        assert isinstance(rig.driver.poll(handle).error, CobotProtectiveStopError)
        assert rig.driver.status().mode is RobotMode.PROTECTIVE_STOP
        rig.driver.halt()  # halting does not release a protective stop; the crew's ack does
        assert not rig.wait_for(lambda: rig.driver.status().available, 4 * rig.heartbeat_s)
        _acknowledge_when_allowed(rig, "unlock_protective_stop", self.motion_s)
        assert rig.wait_for(lambda: rig.driver.status().available, self.motion_s)

    def test_a_silent_robot_is_lost_within_two_heartbeats(self, rig: Rig) -> None:
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.inject("lost")
        assert rig.wait_for(lambda: rig.driver.status().mode is RobotMode.LOST,
                            2.5 * rig.heartbeat_s)
        assert not _running(rig, handle)
        assert isinstance(rig.driver.poll(handle).error, CobotLostError)
        assert not rig.driver.status().available

    def test_close_stops_the_robot(self, rig: Rig) -> None:
        rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.driver.close()
        assert rig.wait_for(lambda: not rig.peer_moving(), self.motion_s)
        rig.driver.close()  # twice is safe
        assert rig.driver.status().mode is RobotMode.DISCONNECTED

    def test_an_unknown_handle_reads_failed(self, rig: Rig) -> None:
        assert rig.driver.poll(987_654).state is MotionState.FAILED

    # --- the safety extension: subscribe, hold, set_speed, acknowledge, a passive connect ---

    def _needs_acknowledge(self, rig: Rig) -> None:
        # every driver carries the crew's acknowledgement (the only path that clears a stop)
        assert type(rig.driver).acknowledge is not CobotDriver.acknowledge, \
            f"{type(rig.driver).__name__} does not implement acknowledge"

    def test_subscribers_hear_a_fault_from_the_drivers_own_thread(self, rig: Rig) -> None:
        heard: list[RobotStatus] = []
        rig.driver.subscribe(heard.append)
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.inject("fault")
        # nobody polls: the driver itself must tell its subscribers
        assert rig.wait_for(lambda: any(s.mode is RobotMode.FAULT for s in heard), self.motion_s)
        fault = next(s for s in heard if s.mode is RobotMode.FAULT)
        assert isinstance(fault.error, CobotFaultError)
        assert rig.wait_for(lambda: not _running(rig, handle), self.motion_s)

    def test_a_held_robot_stops_keeps_its_grip_and_refuses_motions_until_acknowledged(
        self, rig: Rig,
    ) -> None:
        pick = rig.driver.start(Motion("pick", "stud_1", TARGET, 0.05))
        assert rig.wait_for(lambda: not _running(rig, pick), self.motion_s)
        assert rig.driver.status().holding == "stud_1"
        handle = rig.driver.start(Motion("move", "stud_1", ELSEWHERE))
        assert rig.wait_for(rig.peer_moving, self.motion_s)
        rig.driver.hold_for("partner cobot_2 faulted")
        assert rig.wait_for(lambda: not rig.peer_moving(), self.motion_s)
        assert rig.driver.poll(handle).state is not MotionState.RUNNING
        assert rig.driver.status().holding == "stud_1"  # the gripper stays closed
        assert rig.driver.held == "partner cobot_2 faulted"
        assert rig.driver.health()["ok"] is False and rig.driver.health()["held"]
        with pytest.raises(CobotHeldError):
            rig.driver.start(Motion("move", "stud_1", TARGET))
        assert not rig.wait_for(rig.peer_moving, 2 * rig.heartbeat_s)
        rig.driver.acknowledge("resume", "crew:anna")
        assert not rig.driver.held
        again = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(lambda: not _running(rig, again), self.motion_s)
        assert rig.driver.poll(again).state is MotionState.SUCCEEDED, rig.driver.poll(again)

    def test_set_speed_takes_a_fraction_and_motions_still_finish(self, rig: Rig) -> None:
        for bad in (0.0, -0.5, 1.5):
            with pytest.raises(ValueError):
                rig.driver.set_speed(bad)
        rig.driver.set_speed(0.5)
        assert rig.driver.speed == 0.5
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(lambda: not _running(rig, handle), 2 * self.motion_s)
        assert rig.driver.poll(handle).state is MotionState.SUCCEEDED, rig.driver.poll(handle)
        rig.driver.set_speed(1.0)

    def test_an_unknown_acknowledgement_is_refused(self, rig: Rig) -> None:
        with pytest.raises(ValueError):
            rig.driver.acknowledge("format_disk", "crew:anna")

    def test_acknowledging_a_robot_that_is_still_silent_raises_what_remains(self, rig: Rig) -> None:
        rig.inject("lost")
        assert rig.wait_for(lambda: rig.driver.status().mode is RobotMode.LOST,
                            2.5 * rig.heartbeat_s)
        with pytest.raises(CobotError):
            rig.driver.acknowledge("reset_fault", "crew:anna")
        assert not rig.driver.status().available

    def test_connect_again_clears_no_fault(self, rig: Rig) -> None:
        self._needs_acknowledge(rig)
        if not type(rig.driver).connects_to_a_stopped_robot:
            pytest.skip(f"{type(rig.driver).__name__}.connect refuses a stopped robot")
        rig.inject("fault")
        assert rig.wait_for(lambda: rig.driver.status().mode is RobotMode.FAULT, self.motion_s)
        rig.driver.close()
        rig.driver.connect(5.0)
        assert rig.wait_for(lambda: rig.driver.status().mode is not RobotMode.DISCONNECTED,
                            self.motion_s)
        assert not rig.wait_for(lambda: rig.driver.status().available, 4 * rig.heartbeat_s)
        assert rig.driver.status().mode is RobotMode.FAULT
        rig.driver.acknowledge("reset_fault", "crew:anna")
        assert rig.wait_for(lambda: rig.driver.status().available, self.motion_s)


def _acknowledge_when_allowed(rig: Rig, action: str, timeout_s: float) -> None:
    """Acknowledge; a robot may refuse for a while after its stop (UR: 5 s, the emulator 1 s)."""
    errors: list[CobotError] = []

    def attempt() -> bool:
        try:
            rig.driver.acknowledge(action, "contract test")
            return True
        except CobotError as exc:
            errors.append(exc)
            return False

    assert rig.wait_for(attempt, timeout_s), errors[-1:]
