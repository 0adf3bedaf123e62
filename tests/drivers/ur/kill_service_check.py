"""The whole service SIGKILLed while a UR twin moves: the twin's controller must stop the arm.

    python -m tests.drivers.ur.kill_service_check

Runs `framewright run` on configs/site.yaml with the UR twins line switched on, waits until a
twin's arm moves, SIGKILLs the service and prints how long the arm took to stand still and
what the twin's controller logged (about 30 s; not part of `make test`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from drivers.cobots.ur.emulator import ControlClient
from drivers.cobots.ur.twins import twin_host

REPO = Path(__file__).resolve().parents[3]
ROBOTS = ("cobot_1", "cobot_2")


def _site(tmp: Path) -> Path:
    text = (REPO / "configs" / "site.yaml").read_text()
    text = text.replace("# execution: {driver: ur", "execution: {driver: ur")
    text = text.replace("design: designs/", f"design: {REPO}/configs/designs/")
    path = tmp / "site.yaml"
    path.write_text(text)
    return path


def _moving_twin(deadline: float) -> ControlClient:
    clients: dict[str, ControlClient] = {}
    while time.monotonic() < deadline:
        for robot in ROBOTS:
            try:
                client = clients.setdefault(robot, ControlClient(twin_host(robot), timeout_s=1.0))
                if client("state")["moving"]:
                    return client
            except OSError:
                clients.pop(robot, None)
        time.sleep(0.05)
    raise SystemExit("no UR twin started moving")


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        site = _site(Path(tmp))
        service = subprocess.Popen(
            [sys.executable, "-m", "appliance.cli", "run", "--config", str(site), "--port", "0",
             "--store", str(Path(tmp) / "store.db"), "--fresh", "--quiet"],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        try:
            twin = _moving_twin(time.monotonic() + 120)
            os.kill(service.pid, signal.SIGKILL)
            service.wait()
            killed = time.monotonic()
            while twin("state")["moving"] and time.monotonic() - killed < 10:
                time.sleep(0.01)
            print(f"ur_arm_still_after_service_sigkill: {time.monotonic() - killed:.2f} s "
                  "(target <= watchdog period + ramp-down)")
            for event in twin("state")["events"]:
                if event["what"] in ("watchdog", "program stopped"):
                    print(f"  twin: {event['what']}: {event['detail']}")
        finally:
            service.kill()
            service.wait()


if __name__ == "__main__":
    main()
