"""Slow work off the loop thread: a background job per key, results handed back to the loop.

The loop must never wait on a USB stick, an import or a model. `submit(key, job)` runs `job`
in a thread unless a job with that key is still running; a job hands what must change the
loop's state to `post(fn)`, and the loop runs those in `drain()` between cycles (quick).
Generic on purpose: the USB design watcher uses it, and so can a bundle import.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)


class Worker:
    """Background jobs by key, and a queue of closures for the loop thread."""

    def __init__(self) -> None:
        self._running: dict[str, threading.Thread] = {}
        self._posted: queue.SimpleQueue[Callable[[], Any]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self.failures = 0

    def submit(self, key: str, job: Callable[[], Any]) -> bool:
        """Start `job` in a thread; False when the previous job of this key still runs."""
        with self._lock:
            running = self._running.get(key)
            if running is not None and running.is_alive():
                return False
            thread = threading.Thread(target=self._run, args=(key, job), name=f"job-{key}",
                                      daemon=True)
            self._running[key] = thread
        thread.start()
        return True

    def _run(self, key: str, job: Callable[[], Any]) -> None:
        try:
            job()
        except Exception:  # noqa: BLE001 - a failing job is logged, the service goes on
            self.failures += 1
            log.exception("background job %s failed", key)

    def busy(self, key: str) -> bool:
        """Whether a job of this key runs now."""
        thread = self._running.get(key)
        return thread is not None and thread.is_alive()

    def post(self, fn: Callable[[], Any]) -> None:
        """Run `fn` on the loop thread at the next `drain()`."""
        self._posted.put(fn)

    def drain(self) -> int:
        """Run what the jobs posted (call it from the loop thread); returns how many ran."""
        ran = 0
        while True:
            try:
                fn = self._posted.get_nowait()
            except queue.Empty:
                return ran
            fn()
            ran += 1

    def join(self, timeout_s: float = 5.0) -> None:
        """Wait a little for running jobs (at shutdown)."""
        for thread in list(self._running.values()):
            thread.join(timeout=timeout_s)
