"""The cobot driver interface: start a motion, poll it, cancel it (never blocks)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, Any

from appliance.errors import FramewrightError
from appliance.loading import load_class

if TYPE_CHECKING:
    from appliance.execution.settings import ExecutionSettings
    from appliance.planning.settings import RobotSettings

MOTION_KINDS = ("move", "pick", "install", "co_pick", "co_install")


class CobotError(FramewrightError):
    """Root of cobot driver errors."""


class CobotConnectionError(CobotError, ConnectionError):
    """The cobot cannot be reached."""


class CobotTimeoutError(CobotError, TimeoutError):
    """The cobot did not answer in time."""


@dataclass(frozen=True)
class Motion:
    """One cobot action: what to do, for which member, where (design inches)."""

    kind: str
    component_id: str
    target_in: tuple[float, float] = (0.0, 0.0)
    partners: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ValueError(f"unknown motion kind {self.kind!r}; use one of {MOTION_KINDS}")


class MotionState(str, Enum):
    """Where a started motion is."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class MotionStatus:
    """A motion's state and, on failure, why."""

    state: MotionState
    reason: str = ""


class CobotDriver(ABC):
    """One cobot. `start` returns at once; `poll` reports progress; `cancel` stops it."""

    name: str

    @abstractmethod
    def connect(self, timeout_s: float = 2.0) -> None:
        """Reach the cobot (raises CobotConnectionError / CobotTimeoutError)."""

    @abstractmethod
    def close(self) -> None:
        """Release the connection."""

    @abstractmethod
    def start(self, motion: Motion) -> int:
        """Begin a motion; returns a handle for poll/cancel."""

    @abstractmethod
    def poll(self, handle: int) -> MotionStatus:
        """The current state of a started motion (never blocks)."""

    @abstractmethod
    def cancel(self, handle: int) -> None:
        """Stop a running motion (a no-op when it already finished)."""

    def health(self) -> dict[str, Any]:
        """Driver health for the status page."""
        return {"name": self.name, "ok": True}

    def __enter__(self) -> CobotDriver:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


DRIVERS: dict[str, tuple[str, str]] = {
    "virtual": ("appliance.execution.virtual", "VirtualCobot"),
    "can": ("drivers.cobots.can_cobot", "CanCobot"),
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
    factory = load_class(DRIVERS, settings.driver).from_settings
    driver: CobotDriver = factory(robot, settings, clock=clock, seed=seed)
    return driver
