"""A Linux LED class device: /sys/class/leds/<name>/{brightness, max_brightness, trigger}.

Blinking uses the kernel's `timer` trigger (delay_on / delay_off in ms) so a stuck process
cannot freeze the pattern half-way; steady patterns use trigger `none` and brightness.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from appliance.errors import FramewrightError
from appliance.service.led import Pattern, StatusLed


class LedError(FramewrightError, OSError):
    """The LED device cannot be found or written."""


class SysfsLed(StatusLed):
    """Drives one LED through sysfs."""

    def __init__(self, settings: Any) -> None:
        super().__init__()
        self.dir = Path(settings.root) / settings.name
        if not (self.dir / "brightness").exists():
            raise LedError(f"{self.dir}: no such LED (brightness file missing)")
        self.max_brightness = self._read_int("max_brightness", 1)
        self.timer_supported = True

    def _read_int(self, name: str, default: int) -> int:
        try:
            return int((self.dir / name).read_text().strip() or default)
        except (OSError, ValueError):
            return default

    def _write(self, name: str, value: str) -> None:
        try:
            (self.dir / name).write_text(value + "\n")
        except OSError as exc:
            raise LedError(f"{self.dir / name}: cannot write: {exc.strerror or exc}") from None

    def _apply(self, pattern: Pattern) -> None:
        if pattern.on_ms == 0:
            self._write("trigger", "none")
            self._write("brightness", "0")
        elif pattern.off_ms == 0 or not self.timer_supported:
            self._write("trigger", "none")
            self._write("brightness", str(self.max_brightness))
        else:
            self._write("trigger", "timer")
            if not (self.dir / "delay_on").exists():
                self.timer_supported = False  # kernel without ledtrig-timer: show steady on
                self._apply(pattern)
                return
            self._write("delay_on", str(pattern.on_ms))
            self._write("delay_off", str(pattern.off_ms))
            self._write("brightness", str(self.max_brightness))
