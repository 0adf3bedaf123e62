"""Office keys and signed bundles built in code for the update tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from appliance.updates.bundle import Target, pack
from appliance.updates.keys import keygen, load_private

SITE = "site-a"


@dataclass
class Office:
    """An office signing key and a box's keys folder that trusts it."""

    key_path: Path
    pub_path: Path
    kid: str
    keys_dir: Path

    def sign(self, data: bytes, version: str = "2", site: str | None = SITE,
             fleet: str | None = None, name: str = "wall.json", kind: str = "design") -> bytes:
        """A signed bundle carrying one design file."""
        return pack(load_private(self.key_path), kind, version,  # type: ignore[arg-type]
                    Target(site=site, fleet=fleet), [(name, kind, data)])  # type: ignore[list-item]


def make_office(root: Path) -> Office:
    """A new office key, and a keys folder on the 'box' holding its public key."""
    key, pub, kid = keygen(root / "office")
    keys_dir = root / "box-keys"
    keys_dir.mkdir(parents=True)
    (keys_dir / "office.pub").write_bytes(pub.read_bytes())
    return Office(key, pub, kid, keys_dir)


@pytest.fixture(scope="module")
def office(tmp_path_factory) -> Office:
    return make_office(tmp_path_factory.mktemp("office"))
