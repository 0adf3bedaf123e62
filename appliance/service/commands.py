"""`framewright run`: the appliance itself."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the `run` sub-command."""
    p = sub.add_parser("run", help="run the appliance: closed loop, HTTP interface, status page")
    p.add_argument("--config", type=Path, default=None, help="site YAML (default configs/site.yaml)")
    p.add_argument("--validate-config", action="store_true",
                   help="check the configuration and exit (0 valid, 2 invalid)")
    p.add_argument("--until-done", action="store_true", help="stop when the frame is complete")
    p.add_argument("--max-cycles", type=int, default=None, help="stop after this many cycles")
    p.add_argument("--host", default=None, help="override service.http.host")
    p.add_argument("--port", type=int, default=None, help="override service.http.port (0 = free)")
    p.add_argument("--store", type=Path, default=None, help="override service.store")
    p.add_argument("--loop-hz", type=float, default=None, help="override service.loop_hz")
    p.add_argument("--fresh", action="store_true",
                   help="start from an empty store (the old one is kept as *.bak-<time>)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--json", action="store_true", help="with --validate-config: print the config")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from appliance.config import load_config

    config, base = load_config(args.config)
    if args.store is not None:
        config.service.store = args.store.resolve()
    if args.loop_hz is not None:
        config.service.loop_hz = args.loop_hz
    if args.validate_config:
        if args.json:
            print(json.dumps(config.model_dump(mode="json"), indent=1))
        else:
            print(f"{args.config or 'configs/site.yaml'}: valid")
        return 0
    from appliance.service.logs import setup_logging

    setup_logging(args.quiet)  # journald under systemd, plain text on a terminal
    from appliance.service.runner import run_service, set_store_aside, store_path
    from appliance.service.wiring import build_services

    if args.fresh:
        kept = set_store_aside(store_path(config.service.store, base))
        if kept is not None:
            print(f"previous store kept as {kept}")

    return run_service(config, base, build_services, max_cycles=args.max_cycles,
                       until_done=args.until_done, host=args.host, port=args.port,
                       quiet=args.quiet)
