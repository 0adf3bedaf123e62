"""Root exceptions of field updates: a refused bundle names the file and one reason code."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from appliance.errors import BadInputError, FramewrightError

Reason = Literal["unsigned", "tampered", "wrong_key", "revoked_key", "other_site", "older",
                 "malformed", "too_large", "unreadable", "import", "check"]

#: what each reason code means, for the page and the docs
REASONS: dict[str, str] = {
    "unsigned": "the bundle carries no signature",
    "tampered": "the bundle changed after it was signed",
    "wrong_key": "signed by a key this box does not trust",
    "revoked_key": "signed by a revoked key",
    "other_site": "made for another site or fleet",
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
