"""`framewright state` and `framewright eval pss` (heavy modules are imported inside func)."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any


def _design(path: str) -> Any:
    """A components.json (or a DXF, imported on the fly)."""
    if path.lower().endswith((".dxf", ".btlx", ".ifc")):
        from appliance.design.importer import import_design

        return import_design(path)
    from appliance.design.model import load_design

    return load_design(path)


def _config(path: str | None) -> Any:
    from appliance.config import AppConfig, load_config

    if path is None:
        return AppConfig()
    return load_config(Path(path))[0]


def _chain(config: Any) -> Any:
    """The configured back-end chain; back-ends that cannot start are left out (logged)."""
    import logging

    from appliance.agents.base import AgentChain
    from appliance.agents.geometric import GeometricBackend
    from appliance.state.evaluate import backend_for

    backends = []
    for settings in config.agents.chain:
        backend, why = backend_for(settings.type, config)
        if backend is None:
            logging.getLogger(__name__).warning("agent back-end %s left out: %s", settings.type, why)
            continue
        backends.append(backend)
    if not backends:
        backends = [GeometricBackend()]
    return AgentChain(backends, invalid_retries=config.agents.invalid_retries)


def cmd_state(args: argparse.Namespace) -> int:
    """Perceive one frame folder and write state.json, rectangles.json, perception.png (and
    state.png, the state drawn on the design)."""
    import cv2

    from appliance.camera.frame import read_frame_dir
    from appliance.perception.image import render_perception_image
    from appliance.perception.pipeline import perceive
    from appliance.state.synthesis import synthesize

    design = _design(args.design)
    config = _config(args.config)
    frame = read_frame_dir(args.frame)
    from appliance.perception.pose import mark_state, solve_frame_pose

    pose = solve_frame_pose(frame, design, config, Path(args.frame), args.workcell,
                            args.calibration_cache)
    perception = perceive(frame, design, config.perception, profile=args.profile)
    chain = _chain(config)
    try:
        state = synthesize(design, frame, perception, chain, use_filter=config.agents.use_filter,
                           settings=config.state.reconcile)
    finally:
        chain.close()
    mark_state(state, pose)
    from appliance.state.lumber import check_lumber

    lumber = check_lumber(design, perception.evidence)
    if lumber is not None and lumber.mismatch:
        state.attention = [lumber.as_dict()]  # type: ignore[attr-defined]  # an extra key
        print(f"attention: {lumber.message}", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    state.save(out / "state.json")
    perception.save(out / "rectangles.json")
    image = render_perception_image(design, perception)
    cv2.imwrite(str(out / "perception.png"), image[:, :, ::-1])
    from appliance.state.image import render_state_image

    cv2.imwrite(str(out / "state.png"), render_state_image(design, state)[:, :, ::-1])
    if args.json:
        print(json.dumps(state.model_dump(mode="json")))
    else:
        print(f"{design.frame_id}: {len(state.installed)} installed, "
              f"{len(state.uninstalled)} uninstalled (profile {perception.profile}, "
              f"back-end {state.backend}, {len(state.audit)} reconciliation changes, "
              f"pose from {pose.source}) -> {out}")
        if not pose.reliable:
            print(f"warning: state unreliable: {pose.reason}", file=sys.stderr)
    return 0


def _dataset(args: argparse.Namespace, design: Any, tmp: Path) -> Path:
    """--dataset as given, or --recording + --labels written out as a dataset in ``tmp``."""
    from appliance.errors import BadInputError

    if args.recording is None:
        if args.dataset is None:
            raise BadInputError(None, "eval pss needs --dataset DIR or --recording FILE.db3 "
                                      "--labels FILE.json")
        return Path(args.dataset)
    if args.labels is None or args.dataset is not None:
        raise BadInputError(args.recording, "--recording goes with --labels (and no --dataset)")
    from appliance.label.score import labelled_dataset

    labelled_dataset(design, args.recording, args.labels, tmp, args.setting)
    return tmp


def cmd_eval_pss(args: argparse.Namespace) -> int:
    """Table III over a dataset folder."""
    from appliance.state.evaluate import evaluate, format_table

    design = _design(args.design)
    config = _config(args.config)
    names = [n.strip() for n in args.backends.split(",") if n.strip()]
    from appliance.sim.dataset import ProgressBar
    from appliance.workcell import load_workcell

    workcell = load_workcell(args.workcell or config.workcell)
    with tempfile.TemporaryDirectory(prefix="fw-labelled-") as tmp:
        dataset = _dataset(args, design, Path(tmp))
        result = evaluate(design, dataset, names, config, max_frames=args.max_frames,
                          progress=None if args.quiet else ProgressBar("frames"), pose=args.pose,
                          workcell=workcell)
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        print(format_table(result))
    sys.stdout.flush()
    return 0


def register(sub: Any) -> None:
    """Add `state` and `eval pss` to the CLI."""
    p = sub.add_parser("state", help="symbolic state of one captured frame (state.json)")
    p.add_argument("--design", required=True, help="components.json (or a DXF)")
    p.add_argument("--frame", required=True, help="frame folder: color.png, depth.png, camera.json")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--profile", choices=["auto", "indoor", "outdoor"], default="auto")
    p.add_argument("--config", default=None, help="site.yaml (default: built-in settings)")
    p.add_argument("--json", action="store_true", help="print state.json to stdout")
    p.add_argument("--workcell", type=Path, default=None,
                   help="the site's marker layout (workcell.yaml; default: the configuration's)")
    p.add_argument("--calibration-cache", default=None, metavar="DIR|none",
                   help="per-camera calibration cache (default $FRAMEWRIGHT_CACHE_DIR/calibration, else ~/.cache/framewright/calibration)")
    p.set_defaults(func=cmd_state)

    ev = sub.add_parser("eval", help="evaluations over datasets")
    evsub = ev.add_subparsers(dest="eval_command", metavar="EVAL")
    pss = evsub.add_parser("pss", help="state-synthesis accuracy table (paper Table III)")
    pss.add_argument("--design", required=True, help="components.json (or a DXF)")
    pss.add_argument("--dataset", default=None, help="folder of frame folders with truth.json")
    pss.add_argument("--recording", type=Path, default=None,
                     help="a site recording (FILE.db3) scored against --labels instead")
    pss.add_argument("--labels", type=Path, default=None,
                     help="labels from `framewright label` for --recording")
    pss.add_argument("--setting", choices=["indoor", "outdoor"], default="indoor",
                     help="the recording's setting (its column in the table)")
    pss.add_argument("--backends", default="geometric,llama_cpp,openai",
                     help="comma-separated back-end names (rows of the table)")
    pss.add_argument("--config", default=None, help="site.yaml (default: built-in settings)")
    pss.add_argument("--max-frames", type=int, default=None, help="only the first N frames")
    pss.add_argument("--json", action="store_true", help="print the table as JSON")
    pss.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    pss.add_argument("--pose", choices=["site", "oracle", "file"], default="site",
                     help="site: every frame solved on its own as the box does (default); "
                          "oracle: the simulator's true pose (an upper bound); file: camera.json")
    pss.add_argument("--workcell", type=Path, default=None, help="the site's marker layout")
    pss.set_defaults(func=cmd_eval_pss)
