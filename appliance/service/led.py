"""The status LED: one interface, documented patterns, a virtual LED and lazy driver loading.

Patterns (what the crew sees on the box):

| pattern     | looks like                      | means                                            |
|-------------|---------------------------------|--------------------------------------------------|
| `booting`   | short flash once a second       | starting: store, design, camera, calibration     |
| `running`   | steady on                       | the loop runs, every part healthy                |
| `attention` | even blink, 1 Hz                | a person should look: unconfirmed discrepancy    |
|             |                                 | (perception contradicts a confirmation), or the  |
|             |                                 | calibration is lost                              |
| `degraded`  | long on, short off (1.5 s/0.5 s)| working on what still works: camera, VLM or a    |
|             |                                 | cobot is down; see /health                       |
| `fault`     | fast blink, 5 Hz                | cannot work: no design, store unwritable, ...    |
| `off`       | off                             | stopped cleanly                                  |
"""

from __future__ import annotations

import logging
import threading
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Literal

from appliance.loading import load_class

log = logging.getLogger(__name__)
PatternName = Literal["booting", "running", "attention", "degraded", "fault", "off"]


@dataclass(frozen=True)
class Pattern:
    """A blink pattern: milliseconds on and off (off_ms = 0 is steady on, on_ms = 0 is off)."""

    name: PatternName
    on_ms: int
    off_ms: int


PATTERNS: dict[str, Pattern] = {
    "booting": Pattern("booting", 100, 900),
    "running": Pattern("running", 1, 0),
    "attention": Pattern("attention", 500, 500),
    "degraded": Pattern("degraded", 1500, 500),
    "fault": Pattern("fault", 100, 100),
    "off": Pattern("off", 0, 0),
}


class StatusLed(ABC):
    """One status LED; `show()` never blocks (blinking is the kernel's or a timer's job)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pattern: PatternName = "off"
        self.changes = 0
        self.problem = ""  # why the LED cannot show what it should (shown on /health)

    @property
    def pattern(self) -> PatternName:
        """The pattern shown now."""
        return self._pattern

    def show(self, name: PatternName) -> None:
        """Switch to a pattern (no-op when it is already shown)."""
        if name not in PATTERNS:
            raise ValueError(f"unknown LED pattern {name!r}")
        with self._lock:
            if name == self._pattern:
                return
            try:
                self._apply(PATTERNS[name])
            except OSError as exc:  # a failing LED never stops the service
                if not self.problem:
                    log.error("status LED: %s", exc)
                self.problem = f"status LED cannot be written: {exc}"
            self._pattern = name
            self.changes += 1

    @abstractmethod
    def _apply(self, pattern: Pattern) -> None:
        """Drive the hardware to show a pattern."""

    def close(self) -> None:
        """Turn the LED off and release it."""
        self.show("off")


class VirtualLed(StatusLed):
    """An LED in memory: keeps the history of patterns (tests, simulation, the status page)."""

    def __init__(self, settings: Any = None) -> None:
        super().__init__()
        self.history: list[PatternName] = []

    def _apply(self, pattern: Pattern) -> None:
        self.history.append(pattern.name)


# name -> (module, class), imported only when asked for
LEDS: dict[str, tuple[str, str]] = {
    "virtual": ("appliance.service.led", "VirtualLed"),
    "sysfs": ("drivers.led.sysfs", "SysfsLed"),
}


def create_led(settings: Any) -> StatusLed:
    """The LED the settings name (`settings.type`)."""
    led: StatusLed = load_class(LEDS, settings.type)(settings)
    return led
