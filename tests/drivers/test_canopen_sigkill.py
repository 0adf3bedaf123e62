"""The box SIGKILLed mid-motion: the drives (a twin process on the loopback CAN bridge) stop by themselves."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from drivers.cobots.canopen.bridge import Bridge
from tests.conftest import REPO
from tests.drivers.canopen_rig import DriveProcess

EMCY_HEARTBEAT = 0x8130  # CiA 301: heartbeat consumer time-out (the twin's own table, read here)


def test_sigkill_of_the_box_mid_motion_stops_every_drive_within_its_heartbeat_timeout() -> None:
    bridge = Bridge().start()
    twin = DriveProcess(bridge.port, "11,12,13,14")
    box = subprocess.Popen([sys.executable, "-m", "tests.drivers.box_process", "--port", str(bridge.port)],
                           cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert box.stdout is not None and box.stdout.readline().strip() == "moving"
        assert twin.wait(lambda: any(twin.moving.values()), 5.0)
        box.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        assert twin.wait(lambda: not any(twin.moving.values()), 3.0)
        stopped_after = time.monotonic() - t0
        assert stopped_after < 0.3 + 0.4  # the drives' own 1016h time-out, plus scheduling slack
        for node in (11, 12):  # the axes that were moving
            kinds = twin.kinds(node)
            assert "reached" not in kinds[kinds.index("setpoint"):]
        faults = lambda: [e for e in twin.events if e["kind"] == "fault"]  # noqa: E731
        assert twin.wait(lambda: {e["node"] for e in faults()} == {11, 12, 13, 14}, 1.0)
        assert all(e["code"] == EMCY_HEARTBEAT for e in faults())  # they stay faulted until the crew resets
    finally:
        box.kill()
        box.wait(timeout=10)
        twin.close()
        bridge.close()
