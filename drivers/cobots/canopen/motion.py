"""One cobot motion on CiA 402 axes: segments of synchronised profile-position set-points.

A motion is planned whole before anything moves (every pose through the kinematics, every
value inside the software limits), then run by a worker thread: per segment, each axis gets
its profile (6081h/6083h/6084h) scaled so that all axes arrive together, then its set-point
(607Ah, controlword bit 4); the worker waits for every set-point acknowledge (statusword bit 12),
clears bit 4, and waits for target reached (bit 10) on every axis. The gripper acts between
segments. `poll` reads the worker's state and never blocks.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from appliance.execution.driver import CobotError, CobotTimeoutError, Motion, MotionState
from drivers.cobots.canopen.axis import Axis, Profile, profile_time


@dataclass
class Segment:
    """Go to `values` (one per axis, axis units), or act the gripper (`grip`) where the robot is."""

    values: list[float] | None = None
    grip: str = ""
    why: str = ""


def segments_of(motion: Motion, solve: Callable[[object, list[float] | None], list[float]],
                seed: list[float] | None) -> list[Segment]:
    """The motion as segments: approach, target, grip, retreat (raises what the kinematics refuse)."""
    out: list[Segment] = []
    here = seed
    in_place = motion.in_place
    if not in_place:
        if motion.approach_m > 0:
            here = solve(motion.target.raised(motion.approach_m), here)
            out.append(Segment(here, why="approach"))
        here = solve(motion.target, here)
        out.append(Segment(here, why="target"))
    if motion.grip != "keep":
        out.append(Segment(grip=motion.grip, why=motion.grip))
    retreat = float(motion.retreat_m or 0.0)
    if retreat > 0 and not in_place:
        out.append(Segment(solve(motion.target.raised(retreat), here), why="retreat"))
    return out


def synchronised(axes: list[Axis], start: list[float], goal: list[float],
                 speed: float) -> tuple[list[Profile], float]:
    """Profiles for every axis so they arrive together at `speed` (fraction), and the move's time.

    Velocity scaled by s and accelerations by s^2 stretch a trapezoid's time by exactly 1/s,
    so each axis is slowed to the slowest axis's time."""
    nominal = []
    for axis, a, b in zip(axes, start, goal, strict=True):
        s = axis.settings
        nominal.append(profile_time(abs(b - a), s.velocity, s.acceleration, s.deceleration or s.acceleration))
    total = max(nominal, default=0.0) / speed
    profiles = []
    for axis, b, t in zip(axes, goal, nominal, strict=True):
        s = axis.settings
        k = (t / total) if total > 0 and t > 0 else speed
        decel = s.deceleration or s.acceleration
        profiles.append(Profile(axis.to_drive(b), axis.rate(s.velocity * k), axis.rate(s.acceleration * k * k),
                                axis.rate(decel * k * k)))
    return profiles, total


@dataclass
class Run:
    """A started motion and what its worker has got to."""

    motion: Motion
    segments: list[Segment]
    timeout_s: float
    speed: float = 1.0  # the fraction this motion runs at (a co-lift's shared time base slows it)
    state: MotionState = MotionState.RUNNING
    error: CobotError | None = None
    cancel: threading.Event = field(default_factory=threading.Event)
    segment: int = 0
    acked_at: float | None = None  # first set-point acknowledged (the timeout counts from here)
    latencies: list[float] = field(default_factory=list)  # set-point sent -> all axes reached, s


class Worker:
    """Runs one `Run` at a time for a robot; the robot supplies the checks and the gripper."""

    def __init__(self, robot: str, axes: list[Axis], changed: threading.Condition,
                 problem: Callable[[], CobotError | None], grip: Callable[[str, threading.Event], None],
                 speed: Callable[[], float], ack_timeout_s: float, on_fail: Callable[[], None]) -> None:
        self.robot = robot
        self.on_fail = on_fail
        self.axes = axes
        self.changed = changed
        self.problem = problem
        self.grip = grip
        self.speed = speed
        self.ack_timeout_s = ack_timeout_s
        self.at: list[float] | None = None  # where the last segment ended (axis units)

    def run(self, run: Run) -> None:
        """Carry the motion out (the worker thread); ends with its state set."""
        try:
            for i, seg in enumerate(run.segments):
                run.segment = i
                if run.cancel.is_set():
                    break
                if seg.values is None:
                    self.grip(seg.grip, run.cancel)
                elif not self._move(run, seg.values):
                    break
            with self.changed:
                if run.state is MotionState.RUNNING:
                    run.state = MotionState.CANCELLED if run.cancel.is_set() else MotionState.SUCCEEDED
        except CobotError as exc:
            if not run.cancel.is_set():
                self.on_fail()  # stop every axis before the failure shows
            with self.changed:
                if run.state is MotionState.RUNNING:
                    run.state, run.error = (MotionState.CANCELLED, None) if run.cancel.is_set() else (
                        MotionState.FAILED, exc)

    def _move(self, run: Run, goal: list[float]) -> bool:
        """One synchronised set-point on every axis; False when cancelled on the way."""
        problem = self.problem()  # no set-point to a stopped robot (after a grip, say)
        if problem is not None:
            raise problem
        here = [a.position if a.position is not None else g for a, g in zip(self.axes, goal, strict=True)]
        profiles, _ = synchronised(self.axes, here, goal, self.speed())
        for axis, profile in zip(self.axes, profiles, strict=True):
            axis.send_profile(profile)
        sent = time.monotonic()
        for axis, profile in zip(self.axes, profiles, strict=True):
            axis.set_point(profile.target)
        if not self._wait(run, lambda: all(a.acknowledged() for a in self.axes), sent + self.ack_timeout_s,
                          "set-point not acknowledged (statusword bit 12)", "ack", self.ack_timeout_s):
            return False
        run.acked_at = run.acked_at or time.monotonic()
        for axis in self.axes:
            axis.control(axis.cw & ~0x0010)  # the handshake: bit 4 low after bit 12
        deadline = run.acked_at + run.timeout_s
        if not self._wait(run, lambda: all(a.reached() for a in self.axes), deadline,
                          f"{run.motion.kind} not finished {run.timeout_s:g} s after acknowledgement",
                          "motion", run.timeout_s):
            return False
        run.latencies.append(time.monotonic() - sent)
        self.at = goal
        return True

    def _wait(self, run: Run, done: Callable[[], bool], deadline: float, what: str, phase: str,
              timeout_s: float) -> bool:
        with self.changed:
            while True:  # the robot's problem first: a stopped drive's bits are no arrival
                if run.cancel.is_set():
                    return False
                problem = self.problem()
                if problem is not None:
                    raise problem
                if done():
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    raise CobotTimeoutError(self.robot, what, phase, timeout_s)
                self.changed.wait(min(left, 0.05))
        return not run.cancel.is_set()
