"""`framewright calibrate --frame DIR [--workcell FILE]`: markers -> T_camera_design."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `calibrate` sub-command."""
    p = sub.add_parser("calibrate", help="solve T_camera_design from the workcell markers",
                       description="Find the ArUco markers in DIR/color.png, solve the camera "
                       "pose and write it into DIR/camera.json (the rest is kept).")
    p.add_argument("--frame", required=True, type=Path, help="a frame folder (contracts.md)")
    p.add_argument("--workcell", type=Path, default=None, help="workcell YAML (marker layout)")
    p.add_argument("--dry-run", action="store_true", help="report, do not write camera.json")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    """Calibrate one frame folder; exit 1 (one line) when the calibration is refused."""
    from appliance.camera.frame import read_frame_dir
    from appliance.perception.calibration import calibrate
    from appliance.workcell import load_workcell

    frame = read_frame_dir(args.frame)
    workcell = load_workcell(args.workcell)
    cal = calibrate(frame, workcell)
    if not args.dry_run:
        path = args.frame / "camera.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        data["T_camera_design"] = cal.to_dict()["T_camera_design"]
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
        tmp.replace(path)
    result = cal.to_dict() | {"written": not args.dry_run}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"calibrated from markers {cal.marker_ids}: reprojection {cal.error_px:.2f} px, "
              f"pose error on the table {cal.error_in:.3f} in"
              + ("" if args.dry_run else f"; wrote {args.frame / 'camera.json'}"))
    return 0
