"""`framewright label`: serve the labelling page for a recording (heavy imports inside)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def cmd_label(args: argparse.Namespace) -> int:
    """Load the recording, then serve the page until interrupted."""
    from appliance.design.model import load_design
    from appliance.label.app import create_label_app
    from appliance.label.session import LabelSession
    from appliance.service.runner import start_http
    from appliance.workcell import load_workcell

    design = load_design(args.design)
    workcell = load_workcell(args.workcell) if args.workcell else None
    session = LabelSession.load(design, args.recording, args.labels, workcell,
                                every=args.every, max_frames=args.max_frames)
    server = start_http(create_label_app(session), args.host, args.port)
    print(f"labelling {len(session.numbers)} frames of {args.recording.name}: open {server.url} "
          f"(labels saved to {args.labels} after every change; Ctrl-C stops)", flush=True)
    try:
        server.thread.join()
    except KeyboardInterrupt:
        server.stop()
    sys.stdout.flush()
    return 0


def register(sub: Any) -> None:
    """Add the `label` sub-command."""
    p = sub.add_parser("label", help="mark a recording's frames by hand (labels for eval pss)",
                       description="Serve a page that steps through a recording's frames over "
                                   "the design and lets a person mark each component installed, "
                                   "not installed or unclear; labels are saved as JSON.")
    p.add_argument("--recording", required=True, type=Path, help="the recording (FILE.db3)")
    p.add_argument("--design", required=True, type=Path, help="components.json")
    p.add_argument("--labels", required=True, type=Path, help="labels file (created or resumed)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=8090, help="port (0: a free one)")
    p.add_argument("--every", type=int, default=1, help="label every N-th frame only")
    p.add_argument("--max-frames", type=int, default=None, help="at most this many frames")
    p.add_argument("--workcell", type=Path, default=None, help="the site's marker layout")
    p.set_defaults(func=cmd_label)
