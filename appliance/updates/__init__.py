"""Field updates: signed bundles, the box's trusted keys, design staging and software slots.

The box-side entry points (see docs/interfaces.md): `verify` a bundle against a
`TrustStore`, and `Updates.receive` / `Updates.stage` to hold a verified design as pending.
"""

from appliance.updates.bundle import Manifest, Target, Verified, pack, verify, version_key
from appliance.updates.errors import REASONS, BundleRefused, SlotError, UpdateError
from appliance.updates.keys import DEFAULT_KEYS_DIR, TrustStore, keygen

__all__ = ["DEFAULT_KEYS_DIR", "REASONS", "BundleRefused", "Manifest", "SlotError", "Target",
           "TrustStore", "UpdateError", "Verified", "keygen", "pack", "verify", "version_key"]
