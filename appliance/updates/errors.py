"""Root exceptions of field updates: a refused bundle names the file and one reason code."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from appliance.errors import BadInputError, FramewrightError

Reason = Literal["unsigned", "tampered", "wrong_key", "revoked_key", "wrong_role", "expired",
                 "other_site", "other_device", "older", "malformed", "too_large", "unreadable",
                 "import", "check", "floor"]

#: what each reason code means, for the page and the docs
REASONS: dict[str, str] = {
    "unsigned": "the bundle carries no signature",
    "tampered": "the bundle changed after it was signed",
    "wrong_key": "signed by a key this box does not trust",
    "revoked_key": "signed by a revoked key",
    "wrong_role": "signed by a key that may not sign this kind of bundle",
    "expired": "past the expiry its signer gave it",
    "other_site": "made for another site or fleet",
    "other_device": "made for another device",
    "floor": "older than this box's software floor (a downgrade needs an audited crew action)",
    "older": "not newer than the version installed (anti-rollback)",
    "malformed": "not a Framewright bundle",
    "too_large": "larger than this box accepts",
    "unreadable": "the file could not be read",
    "import": "the design in it does not import",
    "check": "the design in it fails the checks",
}


class UpdateError(FramewrightError):
    """Root of the field-update subsystem (bundles, staging, software slots)."""


class BundleRefused(UpdateError, BadInputError):
    """A bundle was refused; `reason` is one of REASONS; nothing stored was changed."""

    def __init__(self, source: str | Path | None, reason: Reason, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        BadInputError.__init__(self, source, f"refused ({reason}): {detail}")


class SlotError(UpdateError):
    """A software release could not be installed, switched or rolled back."""


class DowngradeRefused(UpdateError, BadInputError):
    """Software older than the floor was asked for without naming the version."""
