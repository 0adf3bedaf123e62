"""UR emulators in their own processes on random loopback addresses, and a contract rig over them."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from appliance.execution.poses import Pose
from appliance.execution.settings import URSettings
from drivers.cobots.ur.emulator import ControlClient
from drivers.cobots.ur.kinematics import matrix_to_pose, pose_to_matrix

REPO = Path(__file__).resolve().parents[3]
# Joint positions 0.15 m above the contract's TARGET (keeps every test motion short).
NEAR_TARGET_Q = (0.1226, -3.4479, 1.9338, -0.0567, -1.5708, 1.1698)
FAST = URSettings(
    speed_l=1.0, accel_l=4.0, speed_j=3.0, accel_j=12.0, stop_decel=4.0, keepalive_hz=25.0,
    watchdog_hz=1.0, lost_after_s=0.5, gripper_input=0, grip_s=0.4, connect_timeout_s=10.0,
)


@dataclass
class EmulatorProcess:
    """`python -m drivers.cobots.ur.emulator` at a loopback address nobody else uses."""

    proc: subprocess.Popen[str]
    host: str
    control: ControlClient

    def __call__(self, command: str) -> dict:
        """One control-port command's answer."""
        return self.control(command)

    def close(self) -> None:
        """Terminate the process."""
        self.control.close()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def _every_cpu() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, range(os.cpu_count() or 1))


def spawn_emulator(*args: str, attempts: int = 5, own_cpu: bool = False) -> EmulatorProcess:
    """Start an emulator on a random 127.x.y.z (retried when that address is taken).

    own_cpu: not pinned with the caller (the controller is its own computer; for benches).
    """
    for _ in range(attempts):
        host = f"127.{random.randint(20, 250)}.{random.randint(1, 250)}.{random.randint(2, 250)}"
        proc = subprocess.Popen(
            [sys.executable, "-m", "drivers.cobots.ur.emulator", "--host", host,
             "--exit-with-parent", "2", *args],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
            preexec_fn=_every_cpu if own_cpu else None,
        )
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if line.startswith("ready"):
            return EmulatorProcess(proc, host, ControlClient(host))
        proc.wait(timeout=5)
    raise RuntimeError("no free loopback address for a UR emulator")


def wait_for(predicate: Callable[[], bool], timeout_s: float, step_s: float = 0.01) -> bool:
    """Poll predicate until it holds or the deadline passes."""
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(step_s)
    return True


@dataclass
class URRig:
    """A URCobot connected to an emulator process; the emulator is the far side."""

    emu: EmulatorProcess
    settings: URSettings = field(default_factory=lambda: FAST)
    heartbeat_s: float = 0.5
    driver: object = field(init=False)

    def __post_init__(self) -> None:
        from drivers.cobots.ur.driver import URCobot

        self.driver = URCobot("r", self.emu.host, self.settings)
        self.driver.connect()

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        return wait_for(predicate, timeout_s)

    def inject(self, kind: str) -> None:
        # "lost" stays silent until close() resets the emulator, however slow the test runs (a
        # timed drop ended by itself under load, before the driver was asked to acknowledge)
        self.emu({"fault": "fault", "protective_stop": "protective_stop",
                  "lost": "drop 3600"}[kind])

    def peer_moving(self) -> bool:
        return bool(self.emu("state")["moving"])

    def peer_target(self) -> list[float] | None:
        target = self.emu("state")["last_target"]
        if target is None:
            return None
        return Pose.from_matrix(pose_to_matrix(target), "r").as_list()

    def close(self) -> None:
        self.emu("reset")


def ur_pose_of(pose: Pose) -> list[float]:
    """A Pose as a UR pose vector, through the emulator's own conversion."""
    return matrix_to_pose(pose.matrix())
