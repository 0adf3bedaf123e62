"""Keeps robots connected: a robot that went silent (lost) is connected again.

Connecting clears nothing (CobotDriver.connect): a robot that stopped itself because it lost
the box's heartbeat stays stopped, with its reason on the status page, until the crew
acknowledges it (appliance/execution/safety/monitor.py). The box never resets it.

(The first connect at start is retried by the service: appliance/service/parts.connect_later.)

Runs in its own thread (a connect may block for seconds); the loop only sees each driver's
`status()`, which turns READY again once the robot answers and is enabled.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping

from appliance.execution.driver import CobotDriver, CobotError, RobotMode

log = logging.getLogger(__name__)


class Reconnector:
    """Every `check_s`: connect again drivers lost for `every_s` or longer (never a reset)."""

    def __init__(self, drivers: Mapping[str, CobotDriver], every_s: float, timeout_s: float = 2.0,
                 check_s: float = 1.0) -> None:
        self.drivers = dict(drivers)
        self.every_s = every_s
        self.check_s = min(check_s, every_s)
        self.timeout_s = timeout_s
        self.attempts: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cobot-reconnect", daemon=True)

    def start(self) -> Reconnector:
        """Start checking in the background."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop checking (before the drivers are closed)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=self.timeout_s + 1)

    def check_once(self) -> None:
        """One round: reconnect whoever needs it (errors are logged, the robot stays unavailable)."""
        for name, driver in self.drivers.items():
            if self._stop.is_set():
                return
            status = driver.status()
            if status.mode is not RobotMode.LOST or status.silent_s < self.every_s:
                continue
            self.attempts[name] = self.attempts.get(name, 0) + 1
            try:
                driver.connect(self.timeout_s)
                log.info("cobot %s connected again", name)
            except CobotError as exc:
                log.warning("cobot %s still unreachable: %s", name, exc)

    def _run(self) -> None:
        while not self._stop.wait(self.check_s):
            self.check_once()
