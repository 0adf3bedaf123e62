"""The cobot driver interface: start a motion, poll it, cancel it, halt, hold; never blocks.

Every pose a driver receives is in that robot's own base frame (metres, radians; see
poses.py). Every failure is a `CobotError`, split by phase: reaching the robot
(`CobotConnectionError`, `CobotTimeoutError` with phase "connect"), a command it will not
take (`CobotCommandError`), and what stops a motion (`CobotStopError`: protective stop,
emergency stop, drive fault, lost robot, motion timeout).

Recovery is the crew's: `connect` never resets a fault, powers an arm on or releases brakes;
`acknowledge` (called only for a crew member's PIN-checked acknowledgement) is the only path
that does. `hold` stops a robot until the crew acknowledges; `subscribe` delivers every
change of mode from the driver's own threads (appliance/execution/safety/ reacts to them).
"""

from __future__ import annotations

import functools
import logging
import threading
import time
import weakref
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

from appliance.errors import FramewrightError
from appliance.execution.poses import Pose
from appliance.loading import load_class

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from appliance.execution.settings import ExecutionSettings
    from appliance.planning.settings import RobotSettings

#: move: to the pick approach; pick/co_pick: grasp at the stock; install: place and let go;
#: co_install: place and keep holding (partners let go together, `release`, after all placed);
#: put_back: return a held member (stock or safe drop); retreat: to the robot's home pose.
MOTION_KINDS = ("move", "pick", "install", "co_pick", "co_install", "release", "put_back",
                "retreat")
GRIPS = ("keep", "close", "open")
DEFAULT_GRIP = {"pick": "close", "co_pick": "close", "install": "open", "release": "open",
                "put_back": "open"}


class CobotError(FramewrightError):
    """Root of cobot driver errors; `robot` names the cobot, `recoverable` says a reset may clear it."""

    recoverable = False

    def __init__(self, robot: str, message: str) -> None:
        self.robot = robot
        self.message = message
        super().__init__(f"{robot}: {message}")


class CobotConnectionError(CobotError, ConnectionError):
    """The cobot cannot be reached (connect phase, or the link went down)."""

    recoverable = True


class CobotLostError(CobotConnectionError):
    """A connected cobot stopped answering (heartbeat / keep-alive missed)."""

    def __init__(self, robot: str, message: str, silent_s: float) -> None:
        self.silent_s = silent_s
        super().__init__(robot, message)


class CobotTimeoutError(CobotError, TimeoutError):
    """The cobot did not answer or finish in time; `phase` is connect, ack or motion."""

    recoverable = True

    def __init__(self, robot: str, message: str, phase: str, timeout_s: float) -> None:
        self.phase = phase
        self.timeout_s = timeout_s
        super().__init__(robot, message)


class CobotCommandError(CobotError, ValueError):
    """The cobot refused a command (target out of reach, not enabled, bad mode)."""

    recoverable = True


class CobotStopError(CobotError):
    """Something stopped the robot: its motion is over and it is not available until cleared."""


class CobotProtectiveStopError(CobotStopError):
    """A protective stop (safety system: collision, speed or zone limit); clears after a reset."""

    recoverable = True


class CobotEmergencyStopError(CobotStopError):
    """An emergency stop is pressed; only an operator can release it."""


class CobotFaultError(CobotStopError):
    """A drive or controller fault; `code` is the vendor/CiA error code, `register` CiA 1001h."""

    recoverable = True

    def __init__(self, robot: str, message: str, code: int = 0, register: int = 0) -> None:
        self.code = code
        self.register = register
        super().__init__(robot, message)


class CobotLinkFaultError(CobotFaultError):
    """The robot stopped itself because it lost the box (its heartbeat); the crew resets it."""


class CobotHeldError(CobotStopError):
    """The box holds this robot (a partner's fault, a person too close): nothing moves it until
    the crew acknowledges (or, for a person stop, the person has been clear long enough)."""

    recoverable = True


class CobotFollowingError(CobotFaultError):
    """The robot did not follow its commanded path (following error, or it stopped short)."""


#: crew acknowledgements (`CobotDriver.acknowledge`); "resume" lets a held robot move again
ACK_ACTIONS = ("reset_fault", "enable", "power_on", "release_brakes", "unlock_protective_stop",
               "home", "resume")


@dataclass(frozen=True)
class Motion:
    """One cobot action for one member: where the tool ends (robot base frame) and what the gripper does.

    The driver goes to `target` raised by `approach_m`, then to `target`, acts the gripper,
    and rises by `retreat_m` (None = approach_m). `design_target` is the same point in the
    design frame (status page, simulator). `timeout_s`: the motion must finish this long
    after the robot acknowledged it, or it fails with CobotTimeoutError (None: the driver
    sets one from the motion's distance and speed, safety/supervision.py).
    `duration_s`: a joint motion of a coalition: every end takes this long (one shared time
    base; the driver scales its speed down to it, never up). `in_place`: act the gripper
    where the robot stands (no travel to `target`; `target` is where it was reported).
    """

    kind: str
    component_id: str
    target: Pose = field(default_factory=Pose)
    approach_m: float = 0.0
    grip: str = ""
    retreat_m: float | None = None
    partners: tuple[str, ...] = ()
    design_target: Pose | None = None
    timeout_s: float | None = None
    duration_s: float | None = None
    in_place: bool = False

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ValueError(f"unknown motion kind {self.kind!r}; use one of {MOTION_KINDS}")
        if not self.grip:
            object.__setattr__(self, "grip", DEFAULT_GRIP.get(self.kind, "keep"))
        if self.grip not in GRIPS:
            raise ValueError(f"unknown grip {self.grip!r}; use one of {GRIPS}")
        if self.retreat_m is None:
            object.__setattr__(self, "retreat_m", self.approach_m)
        for label, value in (("approach_m", self.approach_m), ("retreat_m", self.retreat_m)):
            if not 0 <= float(value or 0) <= 1.0:
                raise ValueError(f"{label} must be within [0, 1] m, got {value}")


class MotionState(str, Enum):
    """Where a started motion is."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class MotionStatus:
    """A motion's state and, on failure, why (`error` is the typed cause when there is one)."""

    state: MotionState
    reason: str = ""
    error: CobotError | None = None


class RobotMode(str, Enum):
    """What the robot can do now, as far as the box knows."""

    DISCONNECTED = "disconnected"  # never connected, or closed
    READY = "ready"  # enabled, takes motions
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    FAULT = "fault"
    LOST = "lost"  # heartbeat / keep-alive missed


@dataclass(frozen=True)
class RobotStatus:
    """Liveness of one robot: its mode, the error behind it, what it holds, how long it was silent."""

    mode: RobotMode
    error: CobotError | None = None
    holding: str | None = None
    silent_s: float = 0.0
    tcp: Pose | None = None  # the tool where the robot last reported it (its base frame)
    joints: tuple[Pose, ...] = ()  # its arm's joint origins (base frame), when it reports them

    @property
    def available(self) -> bool:
        """Whether the planner may give this robot work."""
        return self.mode is RobotMode.READY

    @property
    def why(self) -> str:
        """One line for the crew: the mode and its cause."""
        if self.available:
            return "ready"
        detail = self.error.message if self.error is not None else ""
        return f"{self.mode.value}: {detail}" if detail else self.mode.value


class CobotDriver(ABC):
    """One cobot. `start` returns at once; `poll` reports progress; `cancel`/`halt`/`hold` stop it.

    Contract (tests/execution/contract.py runs it against every driver):
    - `connect` reaches the robot within `timeout_s` or raises CobotConnectionError /
      CobotTimeoutError; from then on the box's own keep-alive runs, so the robot stops by
      itself when the box dies. It never resets a fault, never enables a drive that is not
      enabled, never powers an arm on and never releases brakes: a robot found stopped
      stays stopped (its status says why) until the crew acknowledges.
    - `poll` and `status` never block; a robot that stops answering is LOST within two of
      its heartbeat periods and its running motion FAILS with CobotLostError.
    - `subscribe`d callbacks run on every change of mode, from the driver's own threads.
    - `halt` stops every motion now (a controlled stop; the robot stays enabled);
      `close` halts, then releases the connection; both are safe to call twice.
    - `hold` stops every motion now and refuses every later `start` (CobotHeldError) until
      `acknowledge("resume", by)` succeeds; grippers stay as they are.
    - `set_speed` scales the running and later motions (the safety monitor slows robots).
    - `acknowledge` is the only path that clears a fault, enables, powers on, releases brakes,
      unlocks a protective stop or homes; it raises the CobotError that remains.

    The hold bookkeeping lives here: every subclass's `start` is wrapped to refuse while
    held, and its `acknowledge` to lift the hold once "resume" succeeds (no error remains), so
    a driver cannot forget it. The other actions clear the robot's own stop; the hold stays
    until the safety monitor (appliance/execution/safety/) resumes it for the crew.
    """

    name: str

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "start" in cls.__dict__:
            cls.start = _refuse_while_held(cls.__dict__["start"])  # type: ignore[method-assign]
        if "acknowledge" in cls.__dict__:
            cls.acknowledge = _lift_hold_after(cls.__dict__["acknowledge"])  # type: ignore[method-assign]
        if "hold" in cls.__dict__:
            cls.hold = _mark_held(cls.__dict__["hold"])  # type: ignore[method-assign]

    @abstractmethod
    def connect(self, timeout_s: float = 2.0) -> None:
        """Reach the cobot (raises CobotConnectionError / CobotTimeoutError); clears nothing."""

    @abstractmethod
    def close(self) -> None:
        """Halt the cobot and release the connection."""

    @abstractmethod
    def start(self, motion: Motion) -> int:
        """Begin a motion; returns a handle for poll/cancel (raises CobotCommandError if refused,
        CobotHeldError while held)."""

    @abstractmethod
    def poll(self, handle: int) -> MotionStatus:
        """The current state of a started motion (never blocks)."""

    @abstractmethod
    def cancel(self, handle: int) -> None:
        """Stop a running motion (a no-op when it already finished)."""

    @abstractmethod
    def halt(self) -> None:
        """Stop every motion now; the robot stays enabled."""

    @abstractmethod
    def status(self) -> RobotStatus:
        """Liveness: mode, error, held member (never blocks)."""

    # --- the safety extension (safe defaults; drivers override with their robot's own means) ---

    #: whether the driver calls `_publish` itself on every change of mode; if not, `subscribe`
    #: starts a watcher thread that reads `status()` every `watch_s` and publishes changes
    publishes_changes = False
    watch_s = 0.02

    def subscribe(self, callback: Callable[[RobotStatus], None]) -> None:
        """Call `callback(status)` on every change of mode (from the driver's threads; it must
        not block)."""
        with _lock_of(self):
            _subscribers(self).append(callback)
            if not self.publishes_changes and "_watcher" not in self.__dict__:
                self.__dict__["_watcher"] = _start_watcher(self)

    def _publish(self, status: RobotStatus | None = None) -> None:
        """Tell every subscriber the robot's status (drivers call it on a change of mode)."""
        status = status if status is not None else self.status()
        for callback in list(_subscribers(self)):
            try:
                callback(status)
            except Exception:  # a subscriber's bug must not stop the driver's thread
                log.exception("cobot %s: status callback failed", self.name)

    def hold(self) -> None:
        """Stop now and stay stopped until the crew acknowledges; grippers unchanged.

        Default: `halt()` (a controlled stop with the gripper as it is); later starts are
        refused with CobotHeldError (the base class does that for every driver)."""
        self.halt()

    @property
    def held(self) -> str:
        """Why the box holds this robot ("" when it does not)."""
        return str(getattr(self, "_held_why", ""))

    def hold_for(self, why: str) -> None:
        """`hold()` with the reason the crew will see."""
        self._held_why = why or "held"
        self.hold()
        self._publish()

    def set_speed(self, fraction: float) -> None:
        """Scale running and later motions to `fraction` of their speed (0 < fraction <= 1).

        Default: remembered in `speed_fraction`; a driver that cannot scale a running motion
        holds instead of moving faster than asked (see `speed_scaled`)."""
        if not 0 < float(fraction) <= 1:
            raise ValueError(f"speed fraction must be within (0, 1], got {fraction}")
        self.speed_fraction = float(fraction)

    @property
    def speed(self) -> float:
        """The speed fraction in force (1.0 unless `set_speed` lowered it)."""
        return float(getattr(self, "speed_fraction", 1.0))

    #: whether `set_speed` really slows this robot (the safety monitor holds robots that cannot)
    speed_scaled = False
    #: whether `connect` succeeds to a robot found stopped (its status then says why); a
    #: driver that refuses instead raises the stop's CobotError from connect (UR)
    connects_to_a_stopped_robot = True

    def acknowledge(self, action: str, by: str) -> None:
        """The crew's acknowledgement `action` (ACK_ACTIONS) by `by`; raises what remains.

        Default: reset_fault / unlock_protective_stop try `reset()`; resume and the others
        only check that no stop remains (a driver with no such step has nothing to do);
        home is refused (a driver that can home overrides it)."""
        _check_action(action)
        if action == "home":
            raise CobotCommandError(self.name, "this driver cannot home the robot")
        if action in ("reset_fault", "unlock_protective_stop"):
            self.reset()
        status = self.status()
        if status.error is not None and not status.available:
            raise status.error

    def reset(self) -> None:
        """Clear a recoverable stop or fault; raises the CobotError that remains.

        Only `acknowledge` (a crew action) may call it."""
        status = self.status()
        if status.error is not None and not status.available:
            raise status.error

    def info(self) -> dict[str, Any]:
        """Identity for `framewright cobot probe`: vendor, model, firmware, serial."""
        return {}

    def health(self) -> dict[str, Any]:
        """Driver health for the status page."""
        status = self.status()
        held = self.held
        return {"name": self.name, "ok": status.available and not held, "mode": status.mode.value,
                "error": None if status.available else status.why, "holding": status.holding,
                "held": held or None, "speed": self.speed}

    def __enter__(self) -> CobotDriver:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_LOCK = threading.Lock()


def _lock_of(driver: CobotDriver) -> threading.Lock:
    with _LOCK:
        lock = driver.__dict__.get("_subscribe_lock")
        if lock is None:
            lock = driver.__dict__["_subscribe_lock"] = threading.Lock()
        return lock


def _subscribers(driver: CobotDriver) -> list[Callable[[RobotStatus], None]]:
    return driver.__dict__.setdefault("_subscribers", [])


def _start_watcher(driver: CobotDriver) -> threading.Thread:
    """A daemon thread publishing each change of (mode, error, held) of a driver that does not
    publish them itself; it ends with the driver object."""
    ref = weakref.ref(driver)
    period = driver.watch_s

    def watch() -> None:
        last: tuple[Any, ...] | None = None
        while True:
            d = ref()
            if d is None:
                return
            try:
                status = d.status()
            except Exception:  # a driver mid-close; try again
                log.debug("cobot %s: status failed in the watcher", d.name, exc_info=True)
                status = None
            if status is not None:
                now = (status.mode, id(status.error), d.held)
                if now != last:
                    last = now
                    d._publish(status)
            del d
            time.sleep(period)

    thread = threading.Thread(target=watch, name=f"cobot-watch-{driver.name}", daemon=True)
    thread.start()
    return thread


def _check_action(action: str) -> None:
    if action not in ACK_ACTIONS:
        raise ValueError(f"unknown acknowledgement {action!r}; use one of {ACK_ACTIONS}")


def _refuse_while_held(start: Callable[..., int]) -> Callable[..., int]:
    @functools.wraps(start)
    def guarded(self: CobotDriver, motion: Motion) -> int:
        if self.held:
            raise CobotHeldError(self.name, f"held ({self.held}): waiting for the crew")
        return start(self, motion)

    return guarded


def _lift_hold_after(acknowledge: Callable[..., None]) -> Callable[..., None]:
    @functools.wraps(acknowledge)
    def lifting(self: CobotDriver, action: str, by: str) -> None:
        _check_action(action)
        acknowledge(self, action, by)
        if action == "resume" and self.held:
            self._held_why = ""
            log.info("cobot %s: hold lifted by %s", self.name, by)
        self._publish()

    return lifting


def _mark_held(hold: Callable[..., None]) -> Callable[..., None]:
    @functools.wraps(hold)
    def marking(self: CobotDriver) -> None:
        if not self.held:
            self._held_why = "held"
        hold(self)

    return marking


# the base class's own defaults get the same bookkeeping as a subclass's overrides
CobotDriver.acknowledge = _lift_hold_after(CobotDriver.acknowledge)  # type: ignore[method-assign]
CobotDriver.hold = _mark_held(CobotDriver.hold)  # type: ignore[method-assign]


DRIVERS: dict[str, tuple[str, str]] = {
    "virtual": ("appliance.execution.virtual", "VirtualCobot"),
    "canopen": ("drivers.cobots.canopen.driver", "CanopenCobot"),
    "ur": ("drivers.cobots.ur.driver", "URCobot"),
}


def open_driver(
    robot: RobotSettings,
    settings: ExecutionSettings,
    clock: Callable[[], float] | None = None,
    seed: int = 0,
) -> CobotDriver:
    """Create the configured driver for one robot; the module is imported only now.

    clock: time source of virtual cobots (the simulator passes its cycle counter).
    """
    factory = load_class(DRIVERS, settings.driver_of(robot.name)).from_settings
    driver: CobotDriver = factory(robot, settings, clock=clock, seed=seed)
    return driver
