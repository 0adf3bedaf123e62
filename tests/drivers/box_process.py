"""The box side as its own process (for SIGKILL tests): connect a CANopen gantry, enable it, start a long motion."""

from __future__ import annotations

import argparse
import threading

from appliance.execution.canopen_robots import default_gantry
from appliance.execution.driver import Motion
from appliance.execution.poses import TOOL_DOWN, Pose
from appliance.execution.settings import CanopenSettings
from drivers.cobots.canopen.driver import CanopenCobot


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--base-node", type=int, default=10)
    args = parser.parse_args()
    settings = CanopenSettings(interface="socketcand", port=args.port, heartbeat_ms=50, box_timeout_ms=300)
    driver = CanopenCobot("r", default_gantry(args.base_node), settings)
    driver.connect(5.0)
    driver.acknowledge("enable", "test")
    driver.set_speed(0.05)  # a slow, long motion
    driver.start(Motion("move", "stud_1", Pose(2.9, 1.5, 0.2, TOOL_DOWN, frame="r")))
    print("moving", flush=True)
    threading.Event().wait()


if __name__ == "__main__":
    main()
