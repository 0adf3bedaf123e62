"""UR controller emulators started by the box itself, one process per robot (`ur.twins: true`)."""

from __future__ import annotations

import subprocess
import sys
import zlib
from pathlib import Path

from appliance.execution.driver import CobotConnectionError

REPO = Path(__file__).resolve().parents[3]


def twin_host(robot: str) -> str:
    """A loopback address of the robot's own, stable across runs (ur-rtde uses fixed ports)."""
    h = zlib.crc32(robot.encode())
    return f"127.{100 + h % 100}.{(h >> 8) % 250 + 1}.{(h >> 16) % 250 + 2}"


class Twin:
    """`python -m drivers.cobots.ur.emulator` for one robot; it exits soon after the box does."""

    def __init__(self, robot: str, host: str, model: str = "UR10e") -> None:
        self.robot, self.host, self.model = robot, host, model
        self.proc: subprocess.Popen[str] | None = None

    def start(self, timeout_s: float = 20.0) -> None:
        """Start the emulator (no-op while it runs) and wait until it listens."""
        if self.proc is not None and self.proc.poll() is None:
            return
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "drivers.cobots.ur.emulator", "--host", self.host, "--model",
             self.model, "--reach-any", "--powered", "--exit-with-parent", "10"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line.startswith("ready"):
            self.proc.wait(timeout=timeout_s)
            raise CobotConnectionError(self.robot, f"UR twin could not listen on {self.host}")

    def stop(self) -> None:
        """Terminate the emulator."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.proc = None
