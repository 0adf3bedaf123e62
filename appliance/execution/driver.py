"""The cobot driver interface: start a motion, poll it, cancel it, halt; never blocks.

Every pose a driver receives is in that robot's own base frame (metres, radians; see
poses.py). Every failure is a `CobotError`, split by phase: reaching the robot
(`CobotConnectionError`, `CobotTimeoutError` with phase "connect"), a command it will not
take (`CobotCommandError`), and what stops a motion (`CobotStopError`: protective stop,
emergency stop, drive fault, lost robot, motion timeout).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

from appliance.errors import FramewrightError
from appliance.execution.poses import Pose
from appliance.loading import load_class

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
    """The robot stopped itself because it lost the box (its heartbeat); safe to reset once back."""


@dataclass(frozen=True)
class Motion:
    """One cobot action for one member: where the tool ends (robot base frame) and what the gripper does.

    The driver goes to `target` raised by `approach_m`, then to `target`, acts the gripper,
    and rises by `retreat_m` (None = approach_m). `design_target` is the same point in the
    design frame (status page, simulator). `timeout_s`: the motion must finish this long
    after the robot acknowledged it, or it fails with CobotTimeoutError.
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
    """One cobot. `start` returns at once; `poll` reports progress; `cancel`/`halt` stop it.

    Contract (tests/execution/contract.py runs it against every driver):
    - `connect` reaches and enables the robot within `timeout_s` or raises CobotConnectionError
      / CobotTimeoutError; from then on the box's own keep-alive runs, so the robot stops by
      itself when the box dies.
    - `poll` and `status` never block; a robot that stops answering is LOST within two of
      its heartbeat periods and its running motion FAILS with CobotLostError.
    - `halt` stops every motion now (a controlled stop; the robot stays enabled);
      `close` halts, then releases the connection; both are safe to call twice.
    - `reset` tries to clear a recoverable stop or fault (raises the CobotError that remains).
    """

    name: str

    @abstractmethod
    def connect(self, timeout_s: float = 2.0) -> None:
        """Reach and enable the cobot (raises CobotConnectionError / CobotTimeoutError)."""

    @abstractmethod
    def close(self) -> None:
        """Halt the cobot and release the connection."""

    @abstractmethod
    def start(self, motion: Motion) -> int:
        """Begin a motion; returns a handle for poll/cancel (raises CobotCommandError if refused)."""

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

    def reset(self) -> None:
        """Clear a recoverable stop or fault; raises the CobotError that remains."""
        status = self.status()
        if status.error is not None and not status.available:
            raise status.error

    def info(self) -> dict[str, Any]:
        """Identity for `framewright cobot probe`: vendor, model, firmware, serial."""
        return {}

    def health(self) -> dict[str, Any]:
        """Driver health for the status page."""
        status = self.status()
        return {"name": self.name, "ok": status.available, "mode": status.mode.value,
                "error": None if status.available else status.why, "holding": status.holding}

    def __enter__(self) -> CobotDriver:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
