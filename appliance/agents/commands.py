"""`framewright models list|verify`: the model files the local back-end may load, and their state."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the `models` sub-commands."""
    p = sub.add_parser("models", help="model files of the local agent back-end")
    msub = p.add_subparsers(dest="models_command", metavar="ACTION", required=True)
    for name, helptext, check in (
            ("list", "name, file, size, kind and where each model was found", False),
            ("verify", "as list, and check every file's sha256 (exit 1 when one fails)", True)):
        a = msub.add_parser(name, help=helptext)
        a.add_argument("--manifest", type=Path, default=None,
                       help="models manifest (default $FRAMEWRIGHT_MODELS, else the packaged one)")
        a.add_argument("--json", action="store_true", help="print the rows as JSON")
        a.set_defaults(func=_run, check=check)
    t = msub.add_parser("train-match", help="dev only: fit the learned Match agent on labelled "
                        "simulator frames and export it to ONNX (needs the `onnx` package)")
    t.add_argument("--design", required=True, help="components.json (or a DXF)")
    t.add_argument("--dataset", required=True, type=Path, action="append",
                   help="folder of frame folders with truth.json (repeat for more)")
    t.add_argument("--out", required=True, type=Path, help="the .onnx file to write")
    t.add_argument("--seed", type=int, default=27)
    t.add_argument("--max-frames", type=int, default=None, help="per dataset")
    t.set_defaults(func=_train)


def _run(args: argparse.Namespace) -> int:
    from appliance.agents.models import load_manifest, model_rows

    rows = model_rows(load_manifest(args.manifest), check=args.check)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows:
            size = f"{int(r['size']):,} bytes" if r["size"] is not None else "-"  # type: ignore[call-overload]
            print(f"{r['name']}  {r['kind']}  {size}  sha256 {str(r['sha256'])[:12]}...  "
                  f"{r['found'] or 'not found'}: {r['file']}  {r['status']}")
    return 1 if args.check and any(r["status"] != "ok" for r in rows) else 0


def _train(args: argparse.Namespace) -> int:
    import hashlib
    import time

    import numpy as np

    from appliance.agents.learned.train import collect, export, fit
    from appliance.config import AppConfig
    from appliance.state.commands import _design

    design = _design(args.design)
    started = time.monotonic()
    parts = [collect(design, d, AppConfig(), args.max_frames) for d in args.dataset]
    x = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    mlp = fit(x, y, seed=args.seed)
    right = float(((mlp.probabilities(x)[:, 1] >= 0.5) == (y == 1)).mean())
    note = (f"{len(y)} member crops ({int(y.sum())} installed) from "
            f"{', '.join(str(d) for d in args.dataset)}, seed {args.seed}")
    path = export(mlp, args.out, note)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    print(f"{path}: {path.stat().st_size} bytes, sha256 {sha}")
    print(f"{note}; training accuracy {100 * right:.2f}% (not a held-out figure); "
          f"{time.monotonic() - started:.0f} s")
    return 0
