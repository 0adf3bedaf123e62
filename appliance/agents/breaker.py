"""A circuit breaker, so a dead link to a model server costs a few timeouts, not one per frame.

closed -> (``failures`` consecutive failures) -> open -> (``reset_s`` later) -> half-open: one
probe call is let through; its success closes the breaker, its failure opens it again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Literal

State = Literal["closed", "open", "half_open"]


class CircuitBreaker:
    """Consecutive-failure circuit breaker with a single half-open probe."""

    def __init__(self, failures: int = 3, reset_s: float = 60.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if failures < 1 or reset_s <= 0:
            raise ValueError("failures must be >= 1 and reset_s > 0")
        self.failures = failures
        self.reset_s = reset_s
        self._clock = clock
        self._lock = threading.Lock()
        self._state: State = "closed"
        self._consecutive = 0
        self._opened_at = 0.0
        self._probing = False
        self.opened_count = 0

    @property
    def state(self) -> State:
        """The current state (an open breaker whose reset time has passed is half-open)."""
        with self._lock:
            return self._current()

    def _current(self) -> State:
        if self._state == "open" and self._clock() - self._opened_at >= self.reset_s:
            self._state = "half_open"
            self._probing = False
        return self._state

    def retry_in(self) -> float:
        """Seconds until an open breaker lets a probe through (0 when not open)."""
        with self._lock:
            if self._current() != "open":
                return 0.0
            return max(0.0, self.reset_s - (self._clock() - self._opened_at))

    def allow(self) -> bool:
        """Whether a call may go out now (in half-open, only the first caller probes)."""
        with self._lock:
            state = self._current()
            if state == "closed":
                return True
            if state == "half_open" and not self._probing:
                self._probing = True
                return True
            return False

    def release(self) -> None:
        """An admitted call was never made: a half-open breaker may probe again."""
        with self._lock:
            self._probing = False

    def record_success(self) -> None:
        """A call succeeded: close the breaker."""
        with self._lock:
            self._state = "closed"
            self._consecutive = 0
            self._probing = False

    def record_failure(self) -> None:
        """A call failed: count it; open after enough in a row, or at once from half-open."""
        with self._lock:
            state = self._current()
            self._consecutive += 1
            if state == "half_open" or self._consecutive >= self.failures:
                if state != "open":
                    self.opened_count += 1
                self._state = "open"
                self._opened_at = self._clock()
                self._probing = False
