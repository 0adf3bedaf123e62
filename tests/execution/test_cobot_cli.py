"""`framewright cobot probe` and `framewright cobot calibrate` as a crew runs them."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np

from appliance.cli import main
from appliance.execution.poses import Pose
from appliance.workcell import load_workcell
from tests.conftest import REPO


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "appliance.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)


def test_probe_lists_each_robot_and_an_unreachable_canopen_bus_is_a_fault_line(tmp_path) -> None:
    cfg = tmp_path / "site.yaml"
    cfg.write_text("""
team:
  robots:
    - {name: cobot_1, payload_kg: 11.0}
    - {name: cobot_2, payload_kg: 11.0}
execution:
  robots: {cobot_2: {driver: canopen}}
  canopen: {interface: socketcand, port: 1}
""")
    out = _cli("cobot", "probe", "--config", str(cfg), "--json", "--timeout", "0.5")
    assert out.returncode == 1, out.stderr
    rows = {r["robot"]: r for r in json.loads(out.stdout)["robots"]}
    assert rows["cobot_1"]["state"] == "ready" and rows["cobot_1"]["driver"] == "virtual"
    assert rows["cobot_2"]["state"] == "unreachable"
    assert "CobotConnectionError" in rows["cobot_2"]["faults"][0]


def test_calibrate_recovers_the_base_pose_from_three_touched_markers(capsys) -> None:
    truth = Pose(1.5, -0.8, 0.02, 0.0, 0.0, math.radians(75))
    inv = np.linalg.inv(truth.matrix())
    touches = []
    for marker in (0, 2, 4):
        centre = load_workcell().marker_corners(marker).mean(axis=0)
        x, y, z = (inv @ [*centre, 1.0])[:3]
        touches += ["--touch", str(marker), f"{x:.5f}", f"{y:.5f}", f"{z:.5f}"]
    assert main(["cobot", "calibrate", "--robot", "cobot_1", "--json", *touches]) == 0
    base = json.loads(capsys.readouterr().out)["base"]
    assert np.allclose(base, truth.as_list(), atol=1e-4)


def test_calibrate_with_two_points_is_a_one_line_error(capsys) -> None:
    code = main(["cobot", "calibrate", "--robot", "cobot_1", "--touch", "0", "0", "0", "0",
                 "--touch", "1", "1", "0", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "at least 3 touch points" in err and len(err.strip().splitlines()) == 1
