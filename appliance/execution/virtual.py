"""A virtual cobot: motions take simulated time and may fail; shipped for tests and the simulator."""

from __future__ import annotations

import random
import time
from collections.abc import Callable
from dataclasses import dataclass

from appliance.execution.driver import CobotDriver, Motion, MotionState, MotionStatus
from appliance.execution.settings import ActionDurations, ExecutionSettings
from appliance.planning.settings import RobotSettings


@dataclass
class _Running:
    motion: Motion
    end: float
    fails: bool
    cancelled: bool = False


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
        self.connected = False
        self.motions: dict[int, _Running] = {}
        self.history: list[tuple[str, Motion]] = []
        self.fail_next: set[str] = set()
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
        return cls(robot.name, durations, clock, settings.failure_rate, seed)

    def connect(self, timeout_s: float = 2.0) -> None:
        """Nothing to reach: the cobot is in-process."""
        self.connected = True

    def close(self) -> None:
        """Forget running motions."""
        self.connected = False

    def start(self, motion: Motion) -> int:
        """Begin a motion; a motion kind in `fail_next` fails once (for failure tests)."""
        self._next += 1
        fails = motion.kind in self.fail_next or (
            self.failure_rate > 0 and self.rng.random() < self.failure_rate
        )
        self.fail_next.discard(motion.kind)
        self.motions[self._next] = _Running(motion, self.clock() + self.durations.of(motion.kind), fails)
        self.history.append(("start", motion))
        return self._next

    def poll(self, handle: int) -> MotionStatus:
        """Running until its end time; then succeeded, or failed if it was drawn to fail."""
        run = self.motions.get(handle)
        if run is None:
            return MotionStatus(MotionState.FAILED, f"unknown motion handle {handle}")
        if run.cancelled:
            return MotionStatus(MotionState.CANCELLED)
        if self.clock() < run.end:
            return MotionStatus(MotionState.RUNNING)
        if run.fails:
            return MotionStatus(MotionState.FAILED, f"{run.motion.kind} failed (simulated)")
        return MotionStatus(MotionState.SUCCEEDED)

    def cancel(self, handle: int) -> None:
        """Stop a running motion."""
        run = self.motions.get(handle)
        if run is not None and not run.cancelled and self.clock() < run.end:
            run.cancelled = True
            self.history.append(("cancel", run.motion))

    def health(self) -> dict[str, object]:
        """Connected, and how many motions are running."""
        now = self.clock()
        running = sum(1 for r in self.motions.values() if not r.cancelled and now < r.end)
        return {"name": self.name, "ok": self.connected, "driver": "virtual", "running": running}
