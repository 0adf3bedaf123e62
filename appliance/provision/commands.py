"""`framewright provision`: run every provisioning step (appliance.provision.STEPS) in order."""

from __future__ import annotations

import argparse
import importlib
import socket
from pathlib import Path


def _steps() -> list[object]:
    from appliance.provision import STEPS

    return [importlib.import_module(name) for name in STEPS]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the `provision` sub-command with every step's flags."""
    p = sub.add_parser("provision", help="first boot: site files, token and crew PIN, CAN set-up",
                       description="Idempotent: what exists is kept unless a flag changes it.")
    p.add_argument("--root", type=Path, default=Path("/"),
                   help="write under this folder instead of / (images, tests)")
    p.add_argument("--interactive", action="store_true",
                   help="ask for every answer not given as a flag (on a terminal)")
    p.add_argument("--hostname", default=socket.gethostname(),
                   help="name the crew's phones reach the box by (shown in the status-page URL)")
    p.add_argument("--steps", default="",
                   help="only these steps, comma-separated (e.g. secrets); default all")
    for step in _steps():
        step.add_arguments(p)  # type: ignore[attr-defined]
    p.set_defaults(func=_provision)


def _provision(args: argparse.Namespace) -> int:
    from appliance.errors import BadInputError
    from appliance.provision.core import Provision

    ctx = Provision(args, root=args.root.resolve())
    steps = _steps()
    wanted = {w.strip() for w in args.steps.split(",") if w.strip()}
    known = {s.__name__.rsplit(".", 1)[-1] for s in steps}  # type: ignore[attr-defined]
    if wanted - known:
        raise BadInputError("--steps", f"unknown step {sorted(wanted - known)[0]!r}; "
                            f"steps: {', '.join(sorted(known))}")
    lines: list[str] = []
    for step in steps:
        if wanted and step.__name__.rsplit(".", 1)[-1] not in wanted:  # type: ignore[attr-defined]
            continue
        lines.extend(step.run(ctx))  # type: ignore[attr-defined]
    for line in lines:
        print(line)
    print(f"provisioned {ctx.on_box(ctx.etc)}: {len(ctx.changed)} files written, "
          f"{len(ctx.kept)} kept")
    if ctx.changed and args.root == Path("/"):
        print("apply with: systemctl restart framewright")
    return 0
