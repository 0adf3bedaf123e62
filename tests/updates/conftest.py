"""Office keys (one per role) and signed bundles built in code for the update tests."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from appliance.updates.bundle import KIND_ROLE, Target, pack
from appliance.updates.keys import keygen, load_private

SITE = "site-a"


@dataclass
class Office:
    """An office's signing keys and a box's keys folder that trusts them: office.key (plain
    office.pub on the box: designs and configs), software.key and root.key (role files)."""

    key_path: Path
    pub_path: Path
    kid: str
    keys_dir: Path
    root: Path
    software: Path

    def key_for(self, kind: str) -> Path:
        """The signing key of a bundle kind's role."""
        return {"software": self.software, "root": self.root}.get(KIND_ROLE[kind],
                                                                  self.key_path)

    def sign(self, data: bytes, version: str = "2", site: str | None = SITE,
             fleet: str | None = None, name: str = "wall.json", kind: str = "design",
             **manifest) -> bytes:
        """A signed bundle carrying one file (`manifest`: expires, created, device=...)."""
        device = manifest.pop("device", None)
        return pack(load_private(self.key_for(kind)), kind, version,  # type: ignore[arg-type]
                    Target(site=site, fleet=fleet, device=device),
                    [(name, kind, data)], **manifest)  # type: ignore[list-item]


def make_office(root: Path) -> Office:
    """New office keys, and a keys folder on the 'box' holding their public keys."""
    key, pub, kid = keygen(root / "office")
    keys_dir = root / "box-keys"
    keys_dir.mkdir(parents=True)
    (keys_dir / "office.pub").write_bytes(pub.read_bytes())
    keys = {}
    for role in ("root", "software"):
        k, p, i = keygen(root / "office", role)
        (keys_dir / f"{role}-{i}.pub").write_bytes(p.read_bytes())
        keys[role] = k
    return Office(key, pub, kid, keys_dir, keys["root"], keys["software"])


@pytest.fixture(scope="module")
def office(tmp_path_factory) -> Office:
    return make_office(tmp_path_factory.mktemp("office"))
