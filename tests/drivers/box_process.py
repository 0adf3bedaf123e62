"""The box side as its own process (for SIGKILL tests): connect one CANopen robot, start a long motion."""

from __future__ import annotations

import argparse
import threading

from appliance.execution.driver import Motion
from appliance.execution.poses import TOOL_DOWN, Pose
from appliance.execution.settings import CanopenSettings
from drivers.cobots.canopen.driver import CanopenCobot


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--node-id", type=int, default=1)
    args = parser.parse_args()
    settings = CanopenSettings(interface="socketcand", port=args.port, heartbeat_ms=50,
                               box_timeout_ms=300)
    driver = CanopenCobot("r", args.node_id, settings)
    driver.connect(5.0)
    driver.start(Motion("move", "stud_1", Pose(0.9, 0.5, 0.2, TOOL_DOWN, frame="r")))
    print("moving", flush=True)
    threading.Event().wait()


if __name__ == "__main__":
    main()
