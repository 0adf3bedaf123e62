"""Parts that may be missing at boot: opened in the background, retried with back-off.

A camera unplugged, a CAN bus without its adapter or a model still being checked must not
keep the service from starting. :class:`Retrying` runs the opening in a thread, waits a
little for the first attempt (a part that is there is ready for the first cycle), and keeps
trying with exponential back-off; :func:`sync_health` shows every part that is not ready on
/health. :class:`BackgroundCamera` is a camera that raises until its device is open.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Generic, TypeVar

from appliance.errors import BadInputError, FramewrightError
from appliance.execution.driver import (
    CobotConnectionError,
    CobotDriver,
    MotionState,
    MotionStatus,
    RobotMode,
    RobotStatus,
    open_driver,
)

log = logging.getLogger(__name__)
T = TypeVar("T")


class PartMissingError(FramewrightError, OSError):
    """A part is not (yet) available; the loop reports it and carries on."""


class Retrying(Generic[T]):
    """`attempt()` in a background thread until it succeeds; waits double after each failure."""

    def __init__(self, name: str, attempt: Callable[[], T], *, first_wait_s: float = 1.5,
                 initial_s: float = 1.0, max_s: float = 60.0,
                 errors: tuple[type[BaseException], ...] = (Exception,),
                 announce: bool = True) -> None:
        self.name, self.attempt, self.errors, self.announce = name, attempt, errors, announce
        self.initial_s, self.max_s = initial_s, max_s
        self.value: T | None = None
        self.error = ""
        self.attempts = 0
        self.next_try: float | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"open-{name}", daemon=True)
        self._thread.start()
        self._ready.wait(first_wait_s)

    @property
    def ready(self) -> bool:
        """Whether the part is open."""
        return self._ready.is_set()

    def detail(self) -> str:
        """One line for /health."""
        if self.ready:
            return "ok"
        if not self.attempts:
            return f"{self.name}: opening"
        wait = max(0.0, (self.next_try or time.monotonic()) - time.monotonic())
        return (f"{self.name} missing: {self.error} (attempt {self.attempts}, next in "
                f"{wait:.0f} s)")

    def wait(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for the part; True when it is open."""
        return self._ready.wait(timeout_s)

    def get(self) -> T:
        """The open part, or PartMissingError saying why not."""
        if self.value is None:
            raise PartMissingError(self.detail())
        return self.value

    def _run(self) -> None:
        delay = self.initial_s
        while not self._stop.is_set():
            self.attempts += 1
            try:
                value = self.attempt()
            except self.errors as exc:
                self.error = " ".join(str(exc).split())[:300] or type(exc).__name__
                self.next_try = time.monotonic() + delay
                if self.attempts == 1 and self.announce:
                    log.warning("%s not available at start: %s; retrying", self.name, self.error)
                self._stop.wait(delay)
                delay = min(self.max_s, delay * 2)
                continue
            if self._stop.is_set():
                _close(value)
                return
            self.value = value
            self._ready.set()
            if self.attempts > 1:
                log.info("%s available after %d attempts", self.name, self.attempts)
            return

    def stop(self) -> None:
        """Give up trying (and close the part if it was opened meanwhile)."""
        self._stop.set()


def _close(value: Any) -> None:
    close = getattr(value, "close", None)
    if callable(close):
        try:
            close()
        except Exception as exc:  # noqa: BLE001 - closing a part must never end the service
            log.warning("closing failed: %s", exc)


class BackgroundCamera:
    """A camera opened in the background: `read()` raises PartMissingError until it is open."""

    def __init__(self, open_camera: Callable[[], Any], **retry: Any) -> None:
        self.part: Retrying[Any] = Retrying("camera", open_camera, **retry)

    def read(self, timeout_s: float = 2.0) -> Any:
        """The next frame of the open camera."""
        return self.part.get().read(timeout_s=timeout_s)

    def close(self) -> None:
        """Stop trying and release the device."""
        self.part.stop()
        if self.part.value is not None:
            _close(self.part.value)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.part.get(), name)


def sync_health(health: Any, parts: dict[str, Any]) -> None:
    """Show every part that is not ready as down on /health (ready ones report themselves)."""
    for name, part in parts.items():
        if part is None:
            continue
        if part.ready:
            if name in health.parts and health.parts[name].status != "ok":
                health.ok(name, "connected")
            continue
        current = health.parts.get(name)
        if current is None or current.status != "down":
            health.down(name, part.detail())
        else:
            current.detail = part.detail()


def connect_later(name: str, driver: Any) -> Retrying[Any]:
    """Connect a cobot driver in the background, retrying with back-off until it answers
    (returns at once: wait for several with :func:`wait_all`)."""
    from appliance.service.support import PART_ERRORS

    def attempt() -> Any:
        driver.connect()
        return driver

    return Retrying(name, attempt, errors=PART_ERRORS, first_wait_s=0.0)


def wait_all(parts: dict[str, Any], timeout_s: float = 1.5) -> None:
    """Give parts opening side by side up to `timeout_s` in all for their first attempt."""
    deadline = time.monotonic() + timeout_s
    for part in parts.values():
        part.wait(max(0.0, deadline - time.monotonic()))


class LaterLed:
    """The configured status LED, opened in the background when it was missing at start
    (an overlay not loaded yet, permissions not applied); patterns are kept in memory meanwhile
    and the current one is shown as soon as the LED opens."""

    def __init__(self, open_led: Callable[[], Any], first_error: str,
                 initial_s: float = 5.0) -> None:
        from appliance.service.led import VirtualLed

        self.memory = VirtualLed()
        self.first_error = first_error
        self.part: Retrying[Any] = Retrying("led", open_led, first_wait_s=0.0, initial_s=initial_s,
                                            max_s=300.0, announce=False)
        self._shown: Any = None

    @property
    def pattern(self) -> Any:
        """The pattern shown now."""
        return self.memory.pattern

    @property
    def changes(self) -> int:
        """How often the pattern changed."""
        return self.memory.changes

    @property
    def problem(self) -> str:
        """Why the LED is not shown yet ("" once it is, or the real LED's own problem)."""
        if self.part.ready:
            return str(getattr(self.part.value, "problem", ""))
        return f"status LED unavailable: {self.first_error}; retrying"

    def show(self, name: Any) -> None:
        """Switch to a pattern (on the real LED once it is open)."""
        self.memory.show(name)
        self.refresh()

    def refresh(self) -> None:
        """Show the current pattern on the real LED if it has opened since."""
        if self.part.ready and self._shown != self.memory.pattern:
            self.part.get().show(self.memory.pattern)
            self._shown = self.memory.pattern

    def close(self) -> None:
        """Turn the LED off and stop trying."""
        self.part.stop()
        self.show("off")


def open_cobot(robot: Any, settings: Any, clock: Any = None) -> Any:
    """The robot's driver; one that cannot even be created (its library missing, its
    device description unreadable) is a MissingCobot the service runs on without."""
    try:
        return open_driver(robot, settings, clock=clock)
    except BadInputError:
        raise  # a configuration mistake: the CLI says so and exits 2
    except (ImportError, FramewrightError, OSError) as exc:
        log.error("%s: driver cannot be opened: %s", robot.name, exc)
        return MissingCobot(robot.name, f"driver cannot be opened: {exc}")


class MissingCobot(CobotDriver):
    """A robot whose driver could not be created: never connects, never moves."""

    def __init__(self, name: str, reason: str) -> None:
        self.name, self.reason = name, reason
        self.error = CobotConnectionError(name, reason)

    def connect(self, timeout_s: float = 2.0) -> None:
        """Always fails with the reason."""
        raise self.error

    def close(self) -> None:
        """Nothing to release."""

    def start(self, motion: Any) -> int:
        """Nothing can be started."""
        raise self.error

    def poll(self, handle: int) -> MotionStatus:
        """No motion runs."""
        return MotionStatus(MotionState.FAILED, self.reason, self.error)

    def cancel(self, handle: int) -> None:
        """Nothing runs."""

    def halt(self) -> None:
        """Nothing moves."""

    def status(self) -> RobotStatus:
        """Disconnected, with the reason."""
        return RobotStatus(RobotMode.DISCONNECTED, self.error)
