"""Bundle trust: expiry, the signing key's role, the device target, and key lists delivered
in-band (rotation signed by the root key, revocation), kept and re-verified across restarts."""

from __future__ import annotations

import datetime
import json

import pytest

from appliance.cli import main
from appliance.updates.bundle import Target, pack, verify
from appliance.updates.errors import BundleRefused
from appliance.updates.keys import TrustStore, keygen, load_private
from appliance.updates.keysets import key_list_bytes, load_trust
from appliance.updates.ledger import Ledger
from appliance.updates.settings import UpdateSettings
from appliance.updates.staging import Updates
from tests.updates.conftest import SITE, make_office

PAYLOAD = json.dumps({"frame_id": "W1", "components": []}).encode()
NOW = datetime.datetime(2027, 3, 1, tzinfo=datetime.timezone.utc)


def test_an_expired_bundle_is_refused_with_one_line_and_exit_2(office, tmp_path, capsys):
    old = office.sign(PAYLOAD, created="2026-01-01T00:00:00Z", expires="2026-02-01T00:00:00Z")
    trust = TrustStore.load(office.keys_dir)
    with pytest.raises(BundleRefused) as err:
        verify(old, trust, site=SITE, now=NOW)
    assert err.value.reason == "expired" and "expired on 2026-02-01T00:00:00Z" in str(err.value)
    assert verify(old, trust, site=SITE, now=NOW.replace(year=2026, month=1, day=15))
    path = tmp_path / "old.fwb"
    path.write_bytes(old)
    assert main(["bundle", "verify", str(path), "--pub", str(office.keys_dir)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "expired on 2026-02-01T00:00:00Z" in lines[0]


def test_bundle_create_expires_in_30_days_by_default_and_refuses_a_past_date(tmp_path, capsys):
    keygen(tmp_path / "k", "design")
    design = tmp_path / "wall.json"
    design.write_bytes(PAYLOAD)
    base = ["bundle", "create", "--key", str(tmp_path / "k/design.key"), "--design", str(design),
            "--version", "3", "--site", SITE]
    assert main([*base, "--out", str(tmp_path / "a.fwb")]) == 0
    out = capsys.readouterr().out
    expires = datetime.datetime.now(datetime.timezone.utc) + datetime.timedelta(days=30)
    assert f"signed as design, expires {expires:%Y-%m-%d}" in out
    assert main([*base, "--expires", "2020-01-01", "--out", str(tmp_path / "b.fwb")]) == 2
    assert "--expires: 2020-01-01T00:00:00Z is not in the future" in capsys.readouterr().err
    assert main([*base, "--role", "software", "--out", str(tmp_path / "c.fwb")]) == 2
    assert "a design bundle is signed by a design key" in capsys.readouterr().err


def test_a_key_signs_only_its_role(office):
    trust = TrustStore.load(office.keys_dir)
    software = load_private(office.software)
    design_by_software_key = pack(software, "design", "5", Target(site=SITE),
                                  [("w.json", "design", PAYLOAD)], role="design")
    with pytest.raises(BundleRefused) as err:
        verify(design_by_software_key, trust, site=SITE)
    assert err.value.reason == "wrong_role" and "signs software bundles, not design" in \
        str(err.value)
    package_by_design_key = pack(load_private(office.key_path), "package", "5",
                                 Target(site=SITE), [("fw.deb", "package", b"!<arch>\n")])
    with pytest.raises(BundleRefused) as err:  # a plain office.pub never signs software
        verify(package_by_design_key, trust, site=SITE)
    assert err.value.reason == "wrong_role"


def test_a_bundle_for_another_device_is_refused(office):
    trust = TrustStore.load(office.keys_dir)
    for_seven = office.sign(PAYLOAD, device="box-7")
    assert verify(for_seven, trust, site=SITE, device="box-7").manifest.target.device == "box-7"
    for here in ("box-9", None):
        with pytest.raises(BundleRefused) as err:
            verify(for_seven, trust, site=SITE, device=here)
        assert err.value.reason == "other_device"
    assert verify(office.sign(PAYLOAD), trust, site=SITE, device="box-9")  # no device named


def _key_bundle(root_key, version: str, add=(), revoke=()) -> bytes:
    data = key_list_bytes(list(add), list(revoke))
    return pack(load_private(root_key), "keys", version, Target(site=SITE),
                [("keys.json", "keys", data)])


def test_key_rotation_in_band_is_accepted_and_a_revoked_key_is_refused(tmp_path):
    office = make_office(tmp_path / "o")
    new_design, new_design_pub, _ = keygen(tmp_path / "new", "design")
    new_root, new_root_pub, _ = keygen(tmp_path / "new", "root")
    ledger = Ledger(tmp_path / "fw.db")
    updates = Updates(UpdateSettings(keys_dir=office.keys_dir), ledger, site=SITE,
                      event=lambda *a, **k: None)
    by_new_key = pack(load_private(new_design), "design", "2", Target(site=SITE),
                      [("w.json", "design", PAYLOAD)])
    with pytest.raises(BundleRefused) as err:
        updates.verify(by_new_key)
    assert err.value.reason == "wrong_key"
    # the old root key signs a key list: a new design key and a new root key (rotation)
    updates.receive(_key_bundle(office.root, "1", add=[("design", new_design_pub),
                                                       ("root", new_root_pub)]), "usb:keys1")
    assert updates.verify(by_new_key).manifest.version == "2"
    # the new root key revokes every old key (office, software and the old root key)
    old_ids = [k.hex() for k in TrustStore.load(office.keys_dir).keys]
    updates.receive(_key_bundle(new_root, "2", revoke=old_ids), "usb:keys2")
    with pytest.raises(BundleRefused) as err:
        updates.verify(office.sign(PAYLOAD, version="3"))
    assert err.value.reason == "revoked_key"
    with pytest.raises(BundleRefused) as err:  # the old root key can sign nothing more
        updates.receive(_key_bundle(office.root, "3", add=[("software", new_design_pub)]),
                        "usb:keys3")
    assert err.value.reason == "revoked_key"
    with pytest.raises(BundleRefused) as err:  # a key list not newer than the one in force
        updates.receive(_key_bundle(new_root, "2", add=[("software", new_design_pub)]),
                        "usb:keys2b")
    assert err.value.reason == "older"
    with pytest.raises(BundleRefused) as err:  # only a root key signs key lists
        updates.receive(pack(load_private(new_design), "keys", "9", Target(site=SITE),
                             [("keys.json", "keys", key_list_bytes([], []))]), "usb:k9")
    assert err.value.reason == "wrong_role"
    # after a restart the kept chain is verified again from the root keys in /etc
    again = load_trust(office.keys_dir, updates.keysets)
    assert again.keys_version == "2" and bytes.fromhex(office.kid) in again.revoked
    assert verify(by_new_key, again, site=SITE)
    assert [e.status for e in ledger.entries() if e.kind == "keys"] == ["active", "active"]


def test_provision_trusts_a_key_for_one_role_and_names_the_device_once(tmp_path, capsys):
    software, software_pub, kid = keygen(tmp_path / "office", "software")
    root = tmp_path / "box"
    flags = ["provision", "--root", str(root), "--camera", "sim"]
    assert main([*flags, "--trust-key", f"software:{software_pub}"]) == 0
    etc = root / "etc/framewright"
    assert (etc / f"keys/software-{kid}.pub").is_file()
    trust = TrustStore.load(etc / "keys")
    assert trust.roles[bytes.fromhex(kid)] == frozenset({"software"})
    device = (etc / "device-id").read_text().strip()
    assert device.startswith("fw-") and f"device id {device}" in capsys.readouterr().out
    assert main(flags) == 0 and (etc / "device-id").read_text().strip() == device  # kept
    assert main([*flags, "--device-id", "box 7"]) == 2
    assert "--device-id: 'box 7'" in capsys.readouterr().err
    assert main([*flags, "--device-id", "north-7"]) == 0
    assert (etc / "device-id").read_text().strip() == "north-7"
