"""`framewright sim render` and `framewright sim dataset`: synthetic RGB-D frames on disk."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from appliance.errors import BadInputError


def register(sub: Any) -> None:
    """Add the `sim` sub-commands (render one frame, make a dataset)."""
    p = sub.add_parser("sim", help="synthetic workcell: render frames and datasets")
    sim = p.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    r = sim.add_parser("render", help="render one frame folder of a design in a given state")
    r.add_argument("--design", required=True, type=Path, help="components.json (or a DXF)")
    r.add_argument("--installed", default="all", help="all, none, or comma-separated component ids")
    r.add_argument("--out", required=True, type=Path, help="frame folder to write")
    _scene_args(r)
    r.add_argument("--json", action="store_true", help="print the truth as JSON")
    r.set_defaults(func=run_render)

    d = sim.add_parser("dataset", help="render an evaluation dataset (indoor clean/cluttered, outdoor)")
    d.add_argument("--design", required=True, type=Path, help="components.json (or a DXF)")
    d.add_argument("--out", required=True, type=Path, help="folder for the frame folders")
    d.add_argument("--indoor", type=int, default=200, help="indoor frames (half clean, half cluttered)")
    d.add_argument("--outdoor", type=int, default=100, help="outdoor frames (tarp, uncluttered)")
    d.add_argument("--seed", type=int, default=0, help="dataset seed (same seed, same frames)")
    d.add_argument("--workcell", type=Path, default=None, help="workcell.yaml (default configs/)")
    d.add_argument("--json", action="store_true", help="print the summary as JSON")
    d.set_defaults(func=run_dataset)


def _scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--setting", choices=["indoor", "outdoor"], default="indoor")
    p.add_argument("--clutter", action="store_true", help="tools, offcuts, lumber stack, cobots")
    p.add_argument("--people", type=int, default=0, help="crew members in view (0-4)")
    p.add_argument("--seed", type=int, default=0, help="scene seed")
    p.add_argument("--vary", action="store_true", help="vary camera pose, light and style with the seed")
    p.add_argument("--height", type=float, default=None, help="camera height above the table, m")
    p.add_argument("--tilt", type=float, default=None, help="camera tilt off vertical, degrees")
    p.add_argument("--yaw", type=float, default=None, help="camera yaw, degrees")
    p.add_argument("--ideal", action="store_true", help="no sensor noise, blur or depth holes")
    p.add_argument("--pose", choices=["nominal", "stale", "bumped", "true"], default="nominal",
                   help="pose written to camera.json: the workcell's nominal one (default), a stale "
                        "calibration, one from before a bump, or the true one (an oracle); the "
                        "true pose always goes to truth.json")
    p.add_argument("--placement", choices=["crew", "exact"], default="crew",
                   help="members as a crew lays them (up to 0.5 in / 2 deg off, lumber width "
                        "+-2 %%, bowed studs) or exactly on their footprints")
    p.add_argument("--cover-markers", default="", help="comma-separated marker ids to cover")
    p.add_argument("--misplace", default="", help="comma-separated component ids laid clearly "
                                                 "off their footprints (2-4 in, 5-10 deg)")
    p.add_argument("--workcell", type=Path, default=None, help="workcell.yaml (default configs/)")


def load_any_design(path: Path) -> Any:
    """A components.json, or a DXF through the importer."""
    from appliance.design.model import load_design

    if path.suffix.lower() in (".dxf", ".btlx", ".ifc"):
        try:
            from appliance.design.importer import import_design
        except ImportError:
            raise BadInputError(path, "DXF import is not available; pass components.json") from None
        return import_design(path)
    return load_design(path)


def _workcell(path: Path | None) -> Any:
    from appliance.workcell import load_workcell

    return load_workcell(path)


def scene_from_args(args: argparse.Namespace) -> Any:
    """The SceneSpec the command line describes."""
    import numpy as np
    from pydantic import ValidationError

    from appliance.sim.dataset import pose_condition
    from appliance.sim.render.placement import misplacement
    from appliance.sim.scene import MarkerCover, PlacementSpec, SceneSpec, random_scene

    if args.vary:
        scene = random_scene(args.seed, args.setting, args.clutter, args.people)
    else:
        scene = SceneSpec(setting=args.setting, clutter=args.clutter, people=args.people, seed=args.seed)
    cam = scene.camera.model_dump()
    for key, value in (("height_m", args.height), ("tilt_deg", args.tilt), ("yaw_deg", args.yaw)):
        if value is not None:
            cam[key] = value
    rng = np.random.default_rng([args.seed, 17])
    extra = pose_condition(args.pose, rng)
    try:
        covers = [MarkerCover(marker_id=int(t)) for t in _ids(args.cover_markers)]
        misplaced = {cid: misplacement(rng) for cid in _ids(args.misplace)}
    except ValueError as exc:
        raise BadInputError(None, f"--cover-markers / --misplace: {exc}") from None
    placement = PlacementSpec(crew=args.placement == "crew", overrides=misplaced)
    try:
        return SceneSpec.model_validate(
            scene.model_dump() | {"camera": cam, "sensor_effects": not args.ideal,
                                  "placement": placement.model_dump(), "covers": covers}
            | {k: v.model_dump() if hasattr(v, "model_dump") else v for k, v in extra.items()})
    except ValidationError as exc:
        err = exc.errors()[0]
        raise BadInputError(None, f"scene {'.'.join(map(str, err['loc']))}: {err['msg']}") from None


def _ids(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def run_render(args: argparse.Namespace) -> int:
    """Render one frame folder."""
    from appliance.camera.frame import write_frame_dir
    from appliance.sim.render import render_frame

    design = load_any_design(args.design)
    text = args.installed.strip()
    if text == "all":
        installed = design.ids()
    elif text in ("none", ""):
        installed = []
    else:
        installed = [t.strip() for t in text.split(",") if t.strip()]
        unknown = [i for i in installed if i not in set(design.ids())]
        if unknown:
            raise BadInputError(args.design, f"--installed names unknown component(s): {', '.join(unknown)}")
    scene = scene_from_args(args)
    unknown = [c for c in scene.placement.overrides if c not in set(design.ids())]
    if unknown:
        raise BadInputError(args.design, f"--misplace names unknown component(s): {', '.join(unknown)}")
    workcell = _workcell(args.workcell)
    missing = [c.marker_id for c in scene.covers if c.marker_id not in {m.id for m in workcell.markers}]
    if missing:
        raise BadInputError(None, f"--cover-markers: the workcell has no marker {missing[0]}")
    frame = render_frame(design, installed, scene, workcell)
    assert frame.truth is not None
    frame.truth["pose_source"] = args.pose
    write_frame_dir(frame, args.out)
    if args.json:
        print(json.dumps({"out": str(args.out)} | {k: frame.truth[k] for k in
                         ("installed", "setting", "clutter", "people", "visible", "misplaced",
                          "pose_source")}))
    else:
        print(f"wrote {args.out} ({len(installed)} installed, {scene.setting}"
              f"{', cluttered' if scene.clutter else ''})")
    return 0


def run_dataset(args: argparse.Namespace) -> int:
    """Render a dataset with a progress bar on stderr."""
    from appliance.sim.dataset import ProgressBar, make_dataset

    if args.indoor < 0 or args.outdoor < 0 or args.indoor + args.outdoor == 0:
        raise BadInputError(None, "--indoor and --outdoor must be >= 0 and not both 0")
    design = load_any_design(args.design)
    plan = make_dataset(design, args.out, args.indoor, args.outdoor, args.seed,
                        _workcell(args.workcell), progress=ProgressBar(stream=sys.stderr))
    summary = {"out": str(args.out), "frames": len(plan), "indoor": args.indoor,
               "outdoor": args.outdoor, "seed": args.seed,
               "removal_states": sum(1 for p in plan if p["origin"] == "removal")}
    print(json.dumps(summary) if args.json else
          f"wrote {summary['frames']} frames to {args.out} ({args.indoor} indoor, {args.outdoor} outdoor)")
    return 0
