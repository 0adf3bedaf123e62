"""Universal Robots e-Series through ur-rtde: one worker thread owns the link, callers never block.

The worker kicks the controller's RTDE watchdog (so the controller stops the program, and
the arm, when the box dies or the link drops), reads the robot state, and runs each motion
as async moveJ/moveL segments and gripper I/O. Protective stops, e-stops and faults read
back from RTDE as typed errors; a state older than `lost_after_s` means the robot is lost.
ur-rtde itself runs in a child process per robot (linkproc.py): its crashes and hangs on a
lost link end that process, not the service.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import Any

from appliance.errors import ConfigError
from appliance.execution.driver import (
    CobotCommandError,
    CobotConnectionError,
    CobotDriver,
    CobotError,
    CobotFollowingError,
    CobotLostError,
    CobotTimeoutError,
    Motion,
    MotionState,
    MotionStatus,
    RobotMode,
    RobotStatus,
)
from appliance.execution.poses import Pose
from appliance.execution.safety.supervision import reached, segments
from appliance.execution.settings import ExecutionSettings, URSettings
from appliance.planning.settings import RobotSettings
from drivers.cobots.ur import protocol as p
from drivers.cobots.ur.kinematics import pose_to_matrix
from drivers.cobots.ur.link import Snapshot, gripper_closed, safety_error
from drivers.cobots.ur.linkproc import LinkProcess
from drivers.cobots.ur.twins import Twin, twin_host

_MODES = {
    "CobotProtectiveStopError": RobotMode.PROTECTIVE_STOP,
    "CobotEmergencyStopError": RobotMode.EMERGENCY_STOP,
}


#: "reached": within this of the target position (m) and orientation (rad)
REACHED_M, REACHED_RAD = 0.005, 0.02


def _pose_of(tcp: tuple[float, ...] | list[float]) -> Pose:
    """A UR TCP [x, y, z, rx, ry, rz] (rotation vector) as a Pose."""
    return Pose.from_matrix(pose_to_matrix(list(tcp)))


def ur_pose(pose: Pose) -> list[float]:
    """A pose as UR takes it: [x, y, z, rx, ry, rz] (rotation vector)."""
    return [pose.x, pose.y, pose.z, *pose.rotvec()]


@dataclass
class _Job:
    """One motion as the worker runs it: segments, the current one, its deadline."""

    handle: int
    motion: Motion
    steps: list[tuple[str, Any]]
    state: MotionState = MotionState.RUNNING
    reason: str = ""
    error: CobotError | None = None
    index: int = 0
    issued: bool = False
    op_before: int = 0
    step_t: float = 0.0
    done_at: float = 0.0
    deadline: float | None = None
    cancel: bool = False


@dataclass
class _Shared:
    """What callers read without blocking (the worker writes it under the lock)."""

    snap: Snapshot | None = None
    fresh_at: float = 0.0
    last_ts: float = -1.0
    error: CobotError | None = None
    holding: str | None = None
    connected: bool = False
    jobs: dict[int, _Job] = field(default_factory=dict)


class URCobot(CobotDriver):
    """One UR e-Series robot at `host`, driven through ur-rtde."""

    #: a controller in a protective stop, fault or e-stop refuses the connect with that error
    connects_to_a_stopped_robot = False

    def __init__(self, name: str, host: str, settings: URSettings | None = None,
                 clock: Callable[[], float] = time.monotonic, twin: Twin | None = None) -> None:
        self.name, self.host, self.twin = name, host, twin
        self.s = settings or URSettings()
        self.clock = clock
        self.shared = _Shared()
        self.lock = threading.Lock()
        self.requests: queue.Queue[tuple[str, Any]] = queue.Queue()
        self.worker: threading.Thread | None = None
        self.link: LinkProcess | None = None
        self.identity: dict[str, Any] = {}
        self._handle = 0
        self._crew_power = False  # set only while the crew's acknowledgement reconnects
        # one connect at a time: the reconnector and the crew's acknowledgement may both connect,
        # and two RTDE sessions to one controller collide on its input registers
        self._connecting = threading.Lock()

    @classmethod
    def from_settings(cls, robot: RobotSettings, settings: ExecutionSettings,
                      clock: Callable[[], float] | None = None, seed: int = 0) -> URCobot:
        """The driver of one configured robot (`execution.robots.<name>.host` is required)."""
        host = settings.cell(robot.name).host
        if settings.ur.twins:
            host = host or twin_host(robot.name)
            return cls(robot.name, host, settings.ur, twin=Twin(robot.name, host))
        if not host:
            raise ConfigError(None, f"execution.robots.{robot.name}.host is required for driver 'ur'")
        return cls(robot.name, host, settings.ur)

    # -- the CobotDriver interface ------------------------------------------------------
    def connect(self, timeout_s: float | None = None) -> None:
        """Reach the controller, start the control script and the worker. Never powers the
        arm on or releases its brakes (a powered-off arm: CobotFaultError saying so)."""
        with self._connecting:
            self._connect(timeout_s)

    def _connect(self, timeout_s: float | None) -> None:
        if self.worker is not None and self.worker.is_alive():
            return
        if self.twin is not None:
            self.twin.start()
        link = LinkProcess(self.name, self.host, self.s)
        link.open(timeout_s if timeout_s is not None else self.s.connect_timeout_s,
                  power=self._crew_power)
        self.link, self.identity = link, dict(link.identity)
        with self.lock:
            old = self.shared  # a reconnect keeps the motions' outcomes and what the gripper holds
            self.shared = _Shared(connected=True, fresh_at=time.monotonic(), holding=old.holding,
                                  jobs=old.jobs)
        self.requests = queue.Queue()
        snap = self._refresh(link)
        with self.lock:  # closed before this connect (the box restarted): a member it cannot name
            if snap is not None and self.shared.holding is None and gripper_closed(self.s, snap):
                self.shared.holding = "member"
        self.worker = threading.Thread(target=self._run, args=(link, self.requests), daemon=True,
                                       name=f"ur-{self.name}")
        self.worker.start()

    def close(self) -> None:
        """Halt, stop the control script, disconnect (safe twice)."""
        worker = self.worker
        if worker is None:
            if self.twin is not None:
                self.twin.stop()
            return
        done: Future[None] = Future()
        self.requests.put(("close", done))
        lost = self.status().mode is RobotMode.LOST  # the worker may be stuck in a dead link's call
        try:
            done.result(timeout=1.0 if lost else 5.0)
        except FutureTimeout:
            pass
        self.worker = None
        with self.lock:
            for job in self.shared.jobs.values():
                if job.state is MotionState.RUNNING:
                    job.state, job.reason = MotionState.CANCELLED, "driver closed"
            self.shared.connected = False
        if self.twin is not None:
            self.twin.stop()

    def start(self, motion: Motion) -> int:
        """Queue a motion (approach, target, gripper, retreat); raises if the robot is not ready."""
        status = self.status()
        if not status.available:
            raise status.error or CobotConnectionError(self.name, status.why)
        self._handle += 1
        job = _Job(self._handle, motion, self._steps(motion))
        with self.lock:
            self.shared.jobs[job.handle] = job
        self.requests.put(("start", job))
        return job.handle

    def poll(self, handle: int) -> MotionStatus:
        """The motion's state (never blocks)."""
        self.status()
        with self.lock:
            job = self.shared.jobs.get(handle)
            if job is None:
                return MotionStatus(MotionState.FAILED, f"unknown motion handle {handle}")
            return MotionStatus(job.state, job.reason, job.error)

    def cancel(self, handle: int) -> None:
        """Stop a running motion (no-op when it is over)."""
        with self.lock:
            job = self.shared.jobs.get(handle)
            if job is None or job.state is not MotionState.RUNNING:
                return
            job.state, job.reason, job.cancel = MotionState.CANCELLED, "cancelled", True
        self.requests.put(("stop", None))

    def halt(self) -> None:
        """Cancel every motion and stop the arm; the robot stays enabled."""
        with self.lock:
            for job in self.shared.jobs.values():
                if job.state is MotionState.RUNNING:
                    job.state, job.reason, job.cancel = MotionState.CANCELLED, "halted", True
        self.requests.put(("stop", None))

    def status(self) -> RobotStatus:
        """Mode from the last RTDE state; LOST when it is older than `lost_after_s` (never blocks)."""
        with self.lock:
            sh = self.shared
            if not sh.connected:
                return RobotStatus(RobotMode.DISCONNECTED, sh.error, sh.holding)
            silent = time.monotonic() - sh.fresh_at
            if silent > self.s.lost_after_s and not isinstance(sh.error, CobotLostError):
                sh.error = CobotLostError(self.name, f"no state from {self.host} for {silent:.2f} s", silent)
                self._fail_running(sh.error)
            error = sh.error
            holding = sh.holding
            tcp = _pose_of(sh.snap.tcp) if sh.snap is not None else None
        if error is None:
            return RobotStatus(RobotMode.READY, None, holding, silent, tcp)
        if isinstance(error, CobotLostError):
            return RobotStatus(RobotMode.LOST, error, holding, silent, tcp)
        return RobotStatus(_MODES.get(type(error).__name__, RobotMode.FAULT), error, holding,
                           silent, tcp)

    def reset(self) -> None:
        """Clear a recoverable stop or fault (unlock, restart safety, power up, restart the
        script); only `acknowledge` (a crew action) calls it."""
        if self.worker is None or not self.worker.is_alive() or self.status().mode is RobotMode.LOST:
            # a lost link's worker may sit in a ur-rtde call for seconds: leave it, start anew
            self.requests.put(("close", Future()))
            self.worker = None
            self._crew_power = True
            try:
                self.connect()
            finally:
                self._crew_power = False
            return
        done: Future[None] = Future()
        self.requests.put(("reset", done))
        try:
            done.result(timeout=self.s.connect_timeout_s + 2.0)
        except FutureTimeout:
            raise CobotTimeoutError(self.name, "reset did not finish", "connect",
                                    self.s.connect_timeout_s) from None

    def acknowledge(self, action: str, by: str) -> None:
        """The crew's acknowledgement (the only path that clears a stop): unlock a protective
        stop, restart safety after a fault, power on and release the brakes, restart the
        control script, all through the dashboard server (URLink.recover); "resume" only
        checks that nothing remains. Raises the CobotError that remains."""
        if action == "home":
            raise CobotCommandError(self.name, "homing is done at the teach pendant")
        if action != "resume" and not self.status().available:
            self.reset()
        status = self.status()
        if not status.available:
            raise status.error or CobotCommandError(self.name, status.why)

    def info(self) -> dict[str, Any]:
        """Vendor, model, firmware, serial, address."""
        return dict(self.identity) or {"vendor": "Universal Robots", "host": self.host}

    def health(self) -> dict[str, Any]:
        """Health plus driver, controller address and what the controller reports."""
        out = super().health()
        with self.lock:
            snap = self.shared.snap
        out.update(driver="ur", host=self.host)
        if snap is not None:
            out.update(robot_mode=p.ROBOT_MODES.get(snap.robot_mode, snap.robot_mode),
                       safety=p.SAFETY_MODES.get(snap.safety_mode, snap.safety_mode),
                       program=p.RUNTIME_STATES.get(snap.runtime_state, snap.runtime_state))
        return out

    # -- the worker ---------------------------------------------------------------------
    def _steps(self, motion: Motion) -> list[tuple[str, Any]]:
        """Approach from `approach_m` above, the target, the gripper, then rise by `retreat_m`
        (0: stay, e.g. a co-install keeps its end placed); in place: from where it stands."""
        start = None
        if motion.in_place:
            with self.lock:
                snap = self.shared.snap
            start = _pose_of(snap.tcp) if snap is not None else motion.target
        moves = {"travel": "movej", "straight": "movel", "grip": "grip"}
        return [(moves[kind], arg) for kind, arg in segments(motion, start)]

    def _fail_running(self, error: CobotError) -> None:
        for job in self.shared.jobs.values():
            if job.state is MotionState.RUNNING:
                job.state, job.reason, job.error = MotionState.FAILED, error.message, error

    def _refresh(self, link: LinkProcess) -> Snapshot | None:
        """Read the controller's state; the robot error it implies."""
        if not link.connected():
            return None
        snap = link.snapshot()
        with self.lock:
            sh = self.shared
            sh.snap = snap
            if snap.timestamp != sh.last_ts:
                sh.last_ts, sh.fresh_at = snap.timestamp, snap.at
            if isinstance(sh.error, CobotLostError):
                return snap
            error = safety_error(self.name, snap.safety_mode, snap.robot_mode)
            if error is None and snap.runtime_state != p.PLAYING:
                error = CobotCommandError(self.name, "the control script is not running on the controller")
            if error is not None and (sh.error is None or type(sh.error) is not type(error)):
                self._fail_running(error)
            sh.error = error
        return snap

    def _run(self, link: LinkProcess, requests: queue.Queue[tuple[str, Any]]) -> None:
        period = 1.0 / self.s.keepalive_hz
        next_kick = 0.0
        job: _Job | None = None
        while True:
            if requests is not self.requests:  # abandoned by reset(): a new worker took over
                link.close()
                return
            try:
                kind, arg = requests.get(timeout=min(period, 0.01))
            except queue.Empty:
                kind, arg = "", None
            try:
                if kind == "close":
                    link.close()
                    arg.set_result(None)
                    return
                if kind == "reset":
                    self._reset(link, arg)
                    job = None
                elif kind == "stop":
                    link.stop()
                    job = None if job is None or job.cancel else job
                elif kind == "start":
                    if job is not None and job.state is MotionState.RUNNING:
                        self._end(job, MotionState.CANCELLED, "replaced by a new motion")
                    job = arg
                if not link.connected():
                    self._lost(f"RTDE link to {self.host} is down")
                    job = None
                    continue
                if time.monotonic() >= next_kick:
                    link.kick()
                    next_kick = time.monotonic() + period
                snap = self._refresh(link)
                if job is not None and snap is not None:
                    job = self._advance(link, job, snap)
            except RuntimeError as exc:  # ur-rtde lost the controller mid-call
                self._lost(f"ur-rtde: {exc}")
                job = None

    def _lost(self, message: str) -> None:
        with self.lock:
            if not isinstance(self.shared.error, CobotLostError):
                silent = time.monotonic() - self.shared.fresh_at
                self.shared.error = CobotLostError(self.name, message, silent)
                self.shared.fresh_at = -1e9
                self._fail_running(self.shared.error)

    def _reset(self, link: LinkProcess, done: Future[None]) -> None:
        with self.lock:
            error = self.shared.error
        try:
            link.recover(error, self.s.connect_timeout_s)
            with self.lock:
                self.shared.error = None
                self.shared.fresh_at = time.monotonic()
            self._refresh(link)
            with self.lock:
                remaining = self.shared.error
            if remaining is not None:
                raise remaining
            done.set_result(None)
        except CobotError as exc:
            done.set_exception(exc)

    def _end(self, job: _Job, state: MotionState, reason: str = "", error: CobotError | None = None) -> None:
        with self.lock:
            if job.state is MotionState.RUNNING:
                job.state, job.reason, job.error = state, reason, error

    def _advance(self, link: LinkProcess, job: _Job, snap: Snapshot) -> _Job | None:
        """Run the job's current segment; the job while it is still running."""
        if job.state is not MotionState.RUNNING:
            return None
        now = time.monotonic()
        if job.deadline is not None and now > job.deadline:
            link.stop()
            timeout = job.motion.timeout_s or 0.0
            self._end(job, MotionState.FAILED, f"not finished {timeout:.1f} s after acknowledgement",
                      CobotTimeoutError(self.name, f"{job.motion.kind} timed out", "motion", timeout))
            return None
        if job.index >= len(job.steps):
            with self.lock:
                if job.motion.grip == "close":
                    self.shared.holding = job.motion.component_id
                elif job.motion.grip == "open":
                    self.shared.holding = None
            self._end(job, MotionState.SUCCEEDED)
            return None
        kind, arg = job.steps[job.index]
        if kind == "grip":
            return self._grip(link, job, snap, arg, now)
        target = ur_pose(arg)
        if not job.issued:
            ok, job.op_before = link.move(kind, target)
            if not ok:
                self._refresh(link)
                self._end(job, MotionState.FAILED, f"controller refused {kind} to {arg}",
                          self.shared.error or CobotCommandError(self.name, f"{kind} refused"))
                return None
            job.issued, job.step_t = True, now
            if job.deadline is None and job.motion.timeout_s is not None:
                job.deadline = now + job.motion.timeout_s
            return job
        if link.move_done(job.op_before):
            job.done_at = job.done_at or now
            ok, why = reached(_pose_of(snap.tcp), arg, REACHED_M, REACHED_RAD)
            if ok:
                job.index, job.issued, job.done_at = job.index + 1, False, 0.0
            elif now - job.done_at > 0.2:  # an unexpected stop short of the target is a fault
                self._end(job, MotionState.FAILED, f"stopped {why} ({arg})",
                          CobotFollowingError(self.name, f"{kind} stopped {why}"))
                return None
        return job

    def _grip(self, link: LinkProcess, job: _Job, snap: Snapshot, closed: bool, now: float) -> _Job | None:
        if not job.issued:
            link.grip(closed)
            job.issued, job.step_t = True, now
            return job
        if now - job.step_t < (0.05 if self.s.gripper_input is not None else self.s.grip_s):
            return job
        if link.grip_confirmed(snap, closed):
            job.index, job.issued = job.index + 1, False
        elif now - job.step_t > self.s.grip_s:
            self._end(job, MotionState.FAILED, "the gripper did not confirm",
                      CobotCommandError(self.name, f"gripper input {self.s.gripper_input} did not follow"))
            return None
        return job
