"""The `framewright` command line: one CLI, sub-commands registered by each subsystem."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from appliance import __version__
from appliance.errors import BadInputError, FramewrightError

# Each module defines `register(subparsers)` and sets `func=` on the parsers it adds.
# They must import only light modules at top level (heavy work is imported inside `func`).
COMMAND_MODULES = (
    "appliance.design.commands",
    "appliance.sim.commands",
    "appliance.camera.commands",
    "appliance.perception.commands",
    "appliance.state.commands",
    "appliance.agents.commands",
    "appliance.label.commands",
    "appliance.planning.commands",
    "appliance.execution.commands",
    "appliance.service.commands",
    "appliance.provision.commands",
    "appliance.fleet.commands",
    "appliance.updates.commands",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="framewright",
        description="Framewright appliance: design import, perception, state, planning, service.",
    )
    parser.add_argument("--version", action="version", version=f"framewright {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; bad input exits 2 with one line on stderr, never a traceback."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    if args_in == ["--version"]:  # answered before any sub-command module is imported
        print(f"framewright {__version__}")
        return 0
    parser = build_parser()
    args = parser.parse_args(args_in)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except BadInputError as exc:
        print(f"framewright: {exc.one_line()}", file=sys.stderr)
        return 2
    except FramewrightError as exc:
        print(f"framewright: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
