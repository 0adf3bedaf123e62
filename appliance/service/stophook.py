"""The unit's ExecStopPost= hook: the status LED shows `fault` once the service's process is
gone for any reason but a clean stop (crash, watchdog kill, failed start).

systemd sets $SERVICE_RESULT (`success` after a clean stop). The hook never fails the stop:
any problem is printed (to the journal) and it exits 0.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    """Show `fault` unless the service stopped cleanly."""
    parser = argparse.ArgumentParser(prog="python -m appliance.service.stophook")
    parser.add_argument("--config", type=Path, default=None)
    args = parser.parse_args(argv)
    result = os.environ.get("SERVICE_RESULT", "")
    if result == "success":
        return 0  # the service turned the LED off itself
    try:
        from appliance.config import load_config
        from appliance.service.led import create_led

        config, _ = load_config(args.config)
        create_led(config.service.led).show("fault")
    except Exception as exc:  # noqa: BLE001 - a hook must never fail the unit's stop
        print(f"framewright stop hook: LED not set: {exc}", file=sys.stderr)
        return 0
    print(f"framewright stopped ({result or 'unknown'}, exit {os.environ.get('EXIT_STATUS', '?')})"
          ": LED shows fault", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
