"""Provision step: the site token and the crew PIN as root-only credential files.

The unit hands them to the service with LoadCredential= (framewright-token, framewright-pin).
Existing secrets are kept; --rotate-token / --rotate-pin make new ones.
"""

from __future__ import annotations

import argparse

from appliance.errors import BadInputError
from appliance.provision.core import Provision, new_pin, new_token

TOKEN_FILE = "site-token"
PIN_FILE = "crew-pin"
MIN_PIN_DIGITS = 6


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Flags for the secrets."""
    g = p.add_argument_group("secrets")
    g.add_argument("--pin-digits", type=int, default=MIN_PIN_DIGITS,
                   help=f"length of a new crew PIN (at least {MIN_PIN_DIGITS})")
    g.add_argument("--rotate-token", action="store_true", help="replace the site token")
    g.add_argument("--rotate-pin", action="store_true", help="replace the crew PIN")


def run(ctx: Provision) -> list[str]:
    """Create the token and PIN once; report the PIN for the crew."""
    digits = ctx.args.pin_digits
    if not MIN_PIN_DIGITS <= digits <= 12:
        raise BadInputError("--pin-digits", f"must be {MIN_PIN_DIGITS} to 12, not {digits}")
    token_path, _, token_new = ctx.secret(TOKEN_FILE, new_token(), ctx.args.rotate_token)
    pin_path, pin, pin_new = ctx.secret(PIN_FILE, new_pin(digits), ctx.args.rotate_pin)
    if len(pin) < MIN_PIN_DIGITS or not pin.isdigit():
        pin_path, pin, pin_new = ctx.secret(PIN_FILE, new_pin(digits), rotate=True)
    return [f"crew PIN: {pin}{' (new)' if pin_new else ''}  (log in on the status page)",
            f"site token: {ctx.on_box(token_path)}{' (new)' if token_new else ''} "
            "(root only; for tools and the fleet)"]
