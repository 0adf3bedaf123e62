"""A Linux LED class device: /sys/class/leds/<name>/{brightness, max_brightness, trigger}.

Blinking uses the kernel's `timer` trigger (delay_on / delay_off in ms), so a stuck process
cannot freeze the pattern half-way. The kernel creates delay_on/delay_off root-owned each
time the timer trigger is activated, so this driver activates it once and then shows every
pattern through the delays (steady on: delay_off 0; off: delay_on 0), and the udev rule's
permissions stay. When the delays are root-owned anyway, or the kernel has no timer trigger,
the LED blinks in software (a thread writing brightness) and `problem` says why.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

from appliance.errors import FramewrightError
from appliance.service.led import Pattern, StatusLed

log = logging.getLogger(__name__)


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
        self.mode = "timer"  # or "software" once the timer cannot be used
        self._blink = threading.Event()
        self._soft: threading.Thread | None = None
        self._soft_pattern: Pattern | None = None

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

    def trigger(self) -> str:
        """The active trigger (the bracketed one in sysfs)."""
        try:
            text = (self.dir / "trigger").read_text()
        except OSError:
            return ""
        if "[" in text:
            return text.split("[", 1)[1].split("]", 1)[0]
        return text.strip()

    def _apply(self, pattern: Pattern) -> None:
        if self.mode == "timer":
            try:
                self._timer(pattern)
                return
            except PermissionError as exc:
                self.mode = "software"
                self.problem = (f"{exc}: delay_on/delay_off are root-owned (udev rule not "
                                "applied?); blinking in software")
                log.warning("status LED: %s", self.problem)
            except _NoTimer:
                self.mode = "software"
                self.problem = "kernel has no LED timer trigger; blinking in software"
        self._software(pattern)

    def _timer(self, pattern: Pattern) -> None:
        if self.trigger() != "timer":
            self._write("trigger", "timer")  # re-activating would recreate the delay files
        if not (self.dir / "delay_on").exists():
            raise _NoTimer
        on, off = (pattern.on_ms, pattern.off_ms) if pattern.on_ms else (0, 1000)
        order = [("delay_on", on), ("delay_off", off)]
        if on == 0:
            order.reverse()  # never both 0 at once: the kernel would blink at 1 Hz
        for name, value in order:
            try:
                (self.dir / name).write_text(f"{value}\n")
            except PermissionError:
                raise  # root-owned: the caller falls back to software blinking
            except OSError as exc:
                raise LedError(f"{self.dir / name}: cannot write: {exc.strerror or exc}") from None

    def _software(self, pattern: Pattern) -> None:
        if self.trigger() not in ("none", ""):
            self._write("trigger", "none")
        self._soft_pattern = pattern
        if pattern.on_ms == 0 or pattern.off_ms == 0:
            self._blink.clear()
            self._write("brightness", str(self.max_brightness if pattern.on_ms else 0))
            return
        self._blink.set()
        if self._soft is None or not self._soft.is_alive():
            self._soft = threading.Thread(target=self._blinker, name="led", daemon=True)
            self._soft.start()

    def _blinker(self) -> None:
        lit = False
        while True:
            self._blink.wait()
            with self._lock:  # show() holds it: a steady pattern is never overwritten
                pattern = self._soft_pattern
                if pattern is None or not self._blink.is_set():
                    continue
                lit = not lit
                try:
                    (self.dir / "brightness").write_text(f"{self.max_brightness if lit else 0}\n")
                except OSError as exc:
                    self.problem = f"status LED cannot be written: {exc}"
            time.sleep((pattern.on_ms if lit else pattern.off_ms) / 1000)


class _NoTimer(Exception):
    """The kernel offers no timer trigger for this LED."""
