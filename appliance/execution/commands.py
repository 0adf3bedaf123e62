"""`framewright cobot probe` (each robot's state, firmware, faults) and `framewright cobot calibrate`."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    """Add the `cobot` command group."""
    cobot = sub.add_parser("cobot", help="the robots: probe them, calibrate their base poses")
    cobot_sub = cobot.add_subparsers(dest="cobot_command", metavar="COBOT_COMMAND")
    cobot.set_defaults(func=lambda args: (cobot.print_help(), 2)[1])

    probe = cobot_sub.add_parser(
        "probe", help="read each configured robot (passive: nothing moves, nothing is reset); "
        "state, firmware, faults")
    probe.add_argument("--config", type=Path, default=None, help="site YAML (default configs/site.yaml)")
    probe.add_argument("--timeout", type=float, default=3.0, help="seconds per robot to answer")
    probe.add_argument("--json", action="store_true")
    probe.add_argument("--enable", action="store_true",
                       help="the active check: reset faults, enable drives, power arms on and "
                       "release brakes (a person at the cell does this, and is named in the log)")
    probe.set_defaults(func=_probe)

    cal = cobot_sub.add_parser(
        "calibrate", help="a robot's base pose from the tool touched onto table markers")
    cal.add_argument("--config", type=Path, default=None, help="site YAML (for the robot names)")
    cal.add_argument("--robot", required=True, help="team robot name")
    cal.add_argument("--touch", nargs=4, action="append", default=[], metavar=("MARKER", "X", "Y", "Z"),
                     help="marker id and the tool position the robot reports there, base frame, m")
    cal.add_argument("--json", action="store_true")
    cal.set_defaults(func=_calibrate)

    twins = cobot_sub.add_parser(
        "twins", help="start (or --stop) the CAN bridge and CiA 402 twins of execution.canopen")
    twins.add_argument("--config", type=Path, default=None, help="site YAML")
    twins.add_argument("--stop", action="store_true", help="terminate them")
    twins.set_defaults(func=_twins)


#: what `probe --enable` asks of each robot, in order (CobotDriver.acknowledge)
ENABLE_STEPS = ("reset_fault", "enable", "power_on", "release_brakes")


def probe_robots(config: Any, timeout_s: float, enable: bool = False,
                 by: str = "cobot probe") -> list[dict[str, Any]]:
    """Connect, read and close every configured robot (errors become the robot's fault line).

    Passive unless `enable`: connecting clears nothing; `enable` then acknowledges each of
    ENABLE_STEPS as `by` (the active check) and reports what each did."""
    from appliance.execution.driver import CobotError, open_driver

    rows = []
    for robot in config.team.robots:
        row: dict[str, Any] = {"robot": robot.name, "driver": config.execution.driver_of(robot.name)}
        try:
            driver = open_driver(robot, config.execution)
        except (CobotError, ImportError, OSError) as exc:
            rows.append({**row, "state": "unavailable", "faults": [str(exc)]})
            continue
        try:
            driver.connect(timeout_s)
            if enable:
                row["enable"] = {}
                for step in ENABLE_STEPS:
                    try:
                        driver.acknowledge(step, by)
                        row["enable"][step] = "ok"
                    except CobotError as exc:
                        row["enable"][step] = exc.message
            status = driver.status()
            row.update(state=status.mode.value, faults=[] if status.available else [status.why],
                       holding=status.holding, **driver.info())
        except CobotError as exc:
            row.update(state="unreachable", faults=[f"{type(exc).__name__}: {exc.message}"])
        finally:
            driver.close()
        rows.append(row)
    return rows


def _probe(args: argparse.Namespace) -> int:
    from appliance.config import load_config

    config, _ = load_config(args.config)
    import getpass

    by = f"cobot probe --enable ({getpass.getuser()})"
    rows = probe_robots(config, args.timeout, args.enable, by)
    if not args.json:
        print("active check (--enable): faults reset, drives enabled, arms powered on, brakes "
              "released" if args.enable else "passive probe: nothing moved, nothing reset "
              "(--enable for the active check)")
    if args.json:
        print(json.dumps({"schema": "framewright.cobots/1", "robots": rows}, indent=1, default=str))
    else:
        for r in rows:
            ident = " ".join(f"{k}={r[k]}" for k in ("node_id", "device", "firmware", "serial") if k in r)
            faults = "; ".join(r.get("faults", [])) or "-"
            print(f"{r['robot']:<12} {r['driver']:<8} {r['state']:<16} {ident}  faults: {faults}")
    return 0 if all(r["state"] == "ready" for r in rows) else 1


def _calibrate(args: argparse.Namespace) -> int:
    from appliance.config import load_config
    from appliance.errors import BadInputError
    from appliance.execution.calibrate import CalibrationError, base_from_points
    from appliance.workcell import load_workcell

    config, _ = load_config(args.config)
    if args.robot not in {r.name for r in config.team.robots}:
        raise BadInputError(args.config or "site.yaml", f"no robot {args.robot!r} in the team")
    workcell = load_workcell(getattr(config, "workcell", None))
    design, base = [], []
    for marker, *xyz in args.touch:
        try:
            point = [float(v) for v in xyz]
            corners = workcell.marker_corners(int(marker))
        except (ValueError, KeyError):
            raise BadInputError(None, f"--touch {marker}: unknown marker or bad number") from None
        design.append(corners.mean(axis=0).tolist())
        base.append(point)
    try:
        result = base_from_points(design, base)
    except CalibrationError as exc:
        raise BadInputError(None, f"calibrate {args.robot}: {exc}") from None
    pose = [round(v, 5) for v in result.base.as_list()]
    if args.json:
        print(json.dumps({"robot": args.robot, "base": pose, "rms_m": result.rms_m,
                          "worst_m": result.worst_m}))
    else:
        print(f"# {args.robot}: {len(base)} touch points, RMS {result.rms_m * 1000:.2f} mm, "
              f"yaw {math.degrees(pose[5]):.2f} deg")
        print("execution:\n  robots:\n"
              f"    {args.robot}: {{base: {pose}, calibrated: \"touch points, {len(base)} markers\"}}")
    return 0


def _twins(args: argparse.Namespace) -> int:
    from appliance.config import load_config
    from drivers.cobots.canopen.driver import robot_of
    from drivers.cobots.canopen.twins import ensure_drive_twin, runtime_dir, stop_twins, twin_nodes

    config, _ = load_config(args.config)
    settings = config.execution.canopen
    if args.stop:
        stop_twins(settings)
        print(f"stopped the twins of {settings.host}:{settings.port}")
        return 0
    for robot in config.team.robots:
        described = robot_of(robot, settings)
        ensure_drive_twin(settings, robot.name, described)
        print(f"{robot.name}: {described.kind} drive twin, nodes {twin_nodes(described, settings.eds)} "
              f"on {settings.host}:{settings.port}")
    print(f"logs and pid files: {runtime_dir(settings)}")
    return 0
