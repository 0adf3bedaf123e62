"""The box SIGKILLed mid-motion: the robot (a twin over the loopback CAN bridge) stops by itself."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import canopen

from drivers.cobots.canopen.bridge import Bridge
from drivers.cobots.canopen.network import BridgeBus, eds_path
from drivers.cobots.canopen.twin import EMCY_HEARTBEAT, ArmTwin
from tests.conftest import REPO
from tests.drivers.canopen_rig import wait_for


def test_sigkill_of_the_box_mid_motion_stops_the_robot_within_its_heartbeat_timeout() -> None:
    bridge = Bridge().start()
    net = canopen.Network(BridgeBus(channel="can0", host="127.0.0.1", port=bridge.port))
    net.NOTIFIER_CYCLE = 0.05
    net.connect()
    twin = ArmTwin(1, eds_path("framewright-arm"), net, speed_mps=0.05, reach_m=0.0)
    box = subprocess.Popen([sys.executable, "-m", "tests.drivers.box_process", "--port",
                            str(bridge.port)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert box.stdout is not None and box.stdout.readline().strip() == "moving"
        assert wait_for(lambda: twin.moving, 2.0)
        box.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        assert wait_for(lambda: not twin.moving, 2.0)
        stopped_after = time.monotonic() - t0
        assert stopped_after < 0.3 + 0.4  # the robot's own 1016h timeout, plus scheduling slack
        kinds = [e["kind"] for e in twin.events]
        assert "reached" not in kinds and "stopped" in kinds
        assert any(e["kind"] == "emcy" and e["code"] == EMCY_HEARTBEAT for e in twin.events)
        assert twin.state == 0x0008  # FAULT: it stays stopped until the box resets it
    finally:
        box.kill()
        box.wait(timeout=10)
        twin.close()
        net.disconnect()
        bridge.close()
