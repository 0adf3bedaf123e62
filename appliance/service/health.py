"""What works and what does not: per-part health, the overall state and the LED pattern."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Literal

from appliance.service.led import PatternName

log = logging.getLogger(__name__)

PartStatus = Literal["ok", "degraded", "down", "unknown"]
#: a part that is down stops the service from working at all
CRITICAL = frozenset({"store", "design"})


@dataclass
class Part:
    """Health of one part (camera, vlm, cobots, perception, store, design, ...)."""

    name: str
    status: PartStatus = "unknown"
    failures: int = 0
    detail: str = ""
    since: float = field(default_factory=time.time)

    def as_dict(self) -> dict[str, Any]:
        """JSON form for /health."""
        return {"status": self.status, "failures": self.failures, "detail": self.detail,
                "since": self.since}


class Health:
    """Counts consecutive failures per part; a part is down after `fault_after` of them."""

    def __init__(self, fault_after: int = 3) -> None:
        self.fault_after = fault_after
        self.parts: dict[str, Part] = {}
        self.attention: dict[str, str] = {}
        self.booting = True
        self._lock = threading.Lock()

    def _part(self, name: str) -> Part:
        if name not in self.parts:
            self.parts[name] = Part(name)
        return self.parts[name]

    def ok(self, name: str, detail: str = "") -> bool:
        """The part worked; returns True when this is a recovery."""
        with self._lock:
            part = self._part(name)
            recovered = part.status in ("down", "degraded")
            if part.status != "ok":
                part.since = time.time()
            part.status, part.failures, part.detail = "ok", 0, detail
        if recovered:
            log.info("%s recovered", name)
        return recovered

    def degraded(self, name: str, detail: str) -> bool:
        """The part works partly (e.g. a VLM fell back to geometry); True when newly degraded."""
        with self._lock:
            part = self._part(name)
            new = part.status != "degraded"
            if new:
                part.since = time.time()
            part.status, part.detail = "degraded", detail
        return new

    def failed(self, name: str, detail: str) -> bool:
        """The part failed once; returns True when it has just become `down`."""
        with self._lock:
            part = self._part(name)
            part.failures += 1
            part.detail = detail
            if part.failures >= self.fault_after and part.status != "down":
                part.status, part.since = "down", time.time()
                log.error("%s down: %s", name, detail)
                return True
        return False

    def down(self, name: str, detail: str) -> None:
        """The part is known to be missing now (no need to count failures)."""
        with self._lock:
            part = self._part(name)
            if part.status != "down":
                part.since = time.time()
            part.status, part.failures, part.detail = "down", max(part.failures,
                                                                  self.fault_after), detail
        log.error("%s down: %s", name, detail)

    def raise_attention(self, key: str, message: str) -> None:
        """Something a person should look at (cleared with `clear_attention`)."""
        with self._lock:
            self.attention[key] = message

    def clear_attention(self, key: str) -> None:
        """The matter has been dealt with."""
        with self._lock:
            self.attention.pop(key, None)

    def overall(self) -> Literal["booting", "ok", "attention", "degraded", "fault"]:
        """One word for the whole service."""
        with self._lock:
            if any(p.status == "down" for n, p in self.parts.items() if n in CRITICAL):
                return "fault"
            if self.booting:
                return "booting"
            if any(p.status in ("down", "degraded") for p in self.parts.values()):
                return "degraded"
            return "attention" if self.attention else "ok"

    def led_pattern(self) -> PatternName:
        """The LED pattern for the overall state."""
        word = self.overall()
        return "running" if word == "ok" else word

    def as_dict(self) -> dict[str, Any]:
        """JSON form for /health."""
        with self._lock:
            parts = {n: p.as_dict() for n, p in sorted(self.parts.items())}
            attention = dict(self.attention)
        return {"status": self.overall(), "parts": parts, "attention": attention}
