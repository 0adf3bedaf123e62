"""A virtual cobot: motions take simulated time and may fail; shipped for tests and the simulator."""

from __future__ import annotations

import random
import time
from collections.abc import Callable
from dataclasses import dataclass

from appliance.execution.driver import (
    CobotCommandError,
    CobotDriver,
    CobotEmergencyStopError,
    CobotError,
    CobotFaultError,
    CobotFollowingError,
    CobotLostError,
    CobotProtectiveStopError,
    CobotTimeoutError,
    Motion,
    MotionState,
    MotionStatus,
    RobotMode,
    RobotStatus,
)
from appliance.execution.poses import Pose
from appliance.execution.settings import ActionDurations, ExecutionSettings
from appliance.planning.settings import RobotSettings

#: what `inject` can do to a virtual cobot (the same faults the real drivers' twins can raise)
INJECTABLE = ("fault", "protective_stop", "emergency_stop", "lost", "following_error")


@dataclass
class _Running:
    motion: Motion
    end: float
    fails: bool
    started: float = 0.0
    state: MotionState = MotionState.RUNNING
    error: CobotError | None = None


class VirtualCobot(CobotDriver):
    """Motions finish `duration` clock units after they start; some fail at random."""

    def __init__(
        self,
        name: str,
        durations: ActionDurations | None = None,
        clock: Callable[[], float] | None = None,
        failure_rate: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.name = name
        self.durations = durations or ActionDurations()
        self.clock = clock or time.monotonic
        self.failure_rate = failure_rate
        self.rng = random.Random(f"{name}:{seed}")
        self.connected = True  # in-process: usable without connect(); False = stops answering
        self.motions: dict[int, _Running] = {}
        self.history: list[tuple[str, Motion]] = []
        self.fail_next: set[str] = set()
        self.mode = RobotMode.READY  # in-process: usable without connect()
        self.error: CobotError | None = None
        self.holding: str | None = None
        self.pose: Pose | None = None  # where the tool last arrived (base frame)
        self.stall_next: set[str] = set()  # motion kinds that never finish (timeout tests)
        self.timeout_factor = 3.0
        self.speed_scaled = True
        self.publishes_changes = True
        self.seconds = clock is None  # a clock in seconds (not the simulator's cycles)
        self.acks: list[tuple[str, str]] = []  # (action, by) the crew acknowledged
        self._next = 0

    @classmethod
    def from_settings(
        cls,
        robot: RobotSettings,
        settings: ExecutionSettings,
        clock: Callable[[], float] | None = None,
        seed: int = 0,
    ) -> VirtualCobot:
        """A virtual cobot for a configured robot (seconds unless a clock in cycles is given)."""
        durations = settings.durations_s if clock is None else settings.durations_cycles
        cobot = cls(robot.name, durations, clock, settings.failure_rate, seed)
        cobot.timeout_factor = settings.liveness.motion_timeout_factor
        return cobot

    def connect(self, timeout_s: float = 2.0) -> None:
        """Nothing to reach: the cobot is in-process. A stop it had stays (the crew clears it)."""
        self.connected = True
        if self.mode in (RobotMode.DISCONNECTED, RobotMode.LOST):
            self._set(self._mode_of(self.error) if self.error is not None else RobotMode.READY,
                      self.error)

    def close(self) -> None:
        """Halt, then disconnect (the error behind a stop is kept for the next connect)."""
        self.halt()
        self.connected = False
        if self.mode is RobotMode.LOST:
            self.error = None
        self._set(RobotMode.DISCONNECTED, self.error)

    def _set(self, mode: RobotMode, error: CobotError | None) -> None:
        changed = (mode, error) != (self.mode, self.error)
        self.mode, self.error = mode, error
        if changed:
            self._publish()

    @staticmethod
    def _mode_of(error: CobotError) -> RobotMode:
        for kind, mode in ((CobotProtectiveStopError, RobotMode.PROTECTIVE_STOP),
                           (CobotEmergencyStopError, RobotMode.EMERGENCY_STOP),
                           (CobotLostError, RobotMode.LOST)):
            if isinstance(error, kind):
                return mode
        return RobotMode.FAULT

    def start(self, motion: Motion) -> int:
        """Begin a motion; a motion kind in `fail_next` fails once (for failure tests)."""
        if self.mode is not RobotMode.READY:
            raise self.error or CobotCommandError(self.name, f"not ready ({self.mode.value})")
        self._next += 1
        fails = motion.kind in self.fail_next or (
            self.failure_rate > 0 and self.rng.random() < self.failure_rate
        )
        self.fail_next.discard(motion.kind)
        duration = self.durations.of(motion.kind)
        if motion.duration_s is not None and self.seconds:
            duration = max(duration, motion.duration_s)  # one time base with its partners
        if motion.kind in self.stall_next:
            self.stall_next.discard(motion.kind)
            duration = float("inf")
        now = self.clock()
        self.motions[self._next] = _Running(motion, now + duration / self.speed, fails, now)
        self.history.append(("start", motion))
        return self._next

    def poll(self, handle: int) -> MotionStatus:
        """Running until its end time; then succeeded, or failed if it was drawn to fail."""
        run = self.motions.get(handle)
        if run is None:
            return MotionStatus(MotionState.FAILED, f"unknown motion handle {handle}")
        if run.state is MotionState.RUNNING:
            self._advance(run)
        reason = run.error.message if run.error is not None else ""
        return MotionStatus(run.state, reason, run.error)

    def _advance(self, run: _Running) -> None:
        now = self.clock()
        if now < run.end:
            limit = self.durations.of(run.motion.kind) * self.timeout_factor / self.speed
            if now >= run.started + limit:
                run.state = MotionState.FAILED
                run.error = CobotTimeoutError(
                    self.name, f"{run.motion.kind} did not finish in {limit:g}", "motion", limit)
            return
        if run.fails:
            run.state = MotionState.FAILED
            run.error = CobotCommandError(self.name, f"{run.motion.kind} failed (simulated)")
            return
        run.state = MotionState.SUCCEEDED
        if not run.motion.in_place:
            self.pose = run.motion.target
        retreat = run.motion.retreat_m or 0.0
        if retreat > 0 and self.pose is not None:
            self.pose = self.pose.raised(retreat)
        if run.motion.grip == "close":
            self.holding = run.motion.component_id
        elif run.motion.grip == "open":
            self.holding = None

    def cancel(self, handle: int) -> None:
        """Stop a running motion."""
        run = self.motions.get(handle)
        if run is not None and run.state is MotionState.RUNNING:
            self._advance(run)
        if run is not None and run.state is MotionState.RUNNING:
            run.state = MotionState.CANCELLED
            self.history.append(("cancel", run.motion))

    def halt(self) -> None:
        """Stop every running motion."""
        for handle in list(self.motions):
            self.cancel(handle)

    def status(self) -> RobotStatus:
        """Mode, the error behind it and the held member (LOST while it does not answer)."""
        if not self.connected and self.mode is RobotMode.READY:
            return RobotStatus(RobotMode.LOST, CobotLostError(self.name, "not answering", 0.0),
                               self.holding, tcp=self.pose)
        return RobotStatus(self.mode, self.error, self.holding, tcp=self.pose)

    def reset(self) -> None:
        """Clear a recoverable stop or fault (an e-stop or a lost robot stays)."""
        if self.error is not None and not self.error.recoverable:
            raise self.error
        if self.mode is RobotMode.LOST or not self.connected:
            raise self.error or CobotLostError(self.name, "lost", 0.0)
        self._set(RobotMode.READY, None)

    def hold(self) -> None:
        """Stop every running motion; the gripper stays as it is."""
        self.halt()

    def set_speed(self, fraction: float) -> None:
        """Scale the running motions' remaining time and every later motion."""
        old = self.speed
        super().set_speed(fraction)
        now = self.clock()
        for run in self.motions.values():
            if run.state is MotionState.RUNNING and run.end > now:
                run.end = now + (run.end - now) * old / self.speed

    def acknowledge(self, action: str, by: str) -> None:
        """The crew's acknowledgement: reset / unlock clear a recoverable stop; an e-stop must
        be released on the robot first (`release_estop`)."""
        self.acks.append((action, by))
        if action == "home":
            if self.mode is not RobotMode.READY:
                raise self.error or CobotCommandError(self.name, f"not ready ({self.mode.value})")
            return
        if action in ("reset_fault", "unlock_protective_stop", "enable", "power_on",
                      "release_brakes") and self.error is not None:
            self.reset()
        status = self.status()
        if not status.available:
            raise status.error or CobotCommandError(self.name, status.why)

    def release_estop(self) -> None:
        """Someone pulled the e-stop button back up: the robot can now be reset by the crew."""
        if isinstance(self.error, CobotEmergencyStopError):
            self.error = CobotProtectiveStopError(self.name, "emergency stop released; reset needed")
            self._set(RobotMode.PROTECTIVE_STOP, self.error)

    def inject(self, kind: str) -> None:
        """Make the robot stop as a real one would: fault, protective/emergency stop, a
        following error, or go silent."""
        errors: dict[str, tuple[RobotMode, CobotError]] = {
            "fault": (RobotMode.FAULT, CobotFaultError(self.name, "drive fault (simulated)", 0x5530)),
            "protective_stop": (RobotMode.PROTECTIVE_STOP,
                                CobotProtectiveStopError(self.name, "protective stop (simulated)")),
            "emergency_stop": (RobotMode.EMERGENCY_STOP,
                               CobotEmergencyStopError(self.name, "emergency stop (simulated)")),
            "lost": (RobotMode.LOST, CobotLostError(self.name, "heartbeat lost (simulated)", 0.0)),
            "following_error": (RobotMode.FAULT, CobotFollowingError(
                self.name, "following error: the arm did not follow its path (simulated)", 0x8611)),
        }
        if kind not in errors:
            raise ValueError(f"unknown fault {kind!r}; use one of {INJECTABLE}")
        mode, error = errors[kind]
        for run in self.motions.values():
            if run.state is MotionState.RUNNING:
                run.state, run.error = MotionState.FAILED, error
        self._set(mode, error)

    def moving(self) -> bool:
        """Whether a motion is running (the peer's view)."""
        now = self.clock()
        return any(r.state is MotionState.RUNNING and now < r.end for r in self.motions.values())

    def health(self) -> dict[str, object]:
        """Connected, mode, and how many motions are running."""
        out = super().health()
        out["driver"] = "virtual"
        out["running"] = sum(1 for r in self.motions.values() if r.state is MotionState.RUNNING)
        return out
