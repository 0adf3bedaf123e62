"""Signed bundles: every byte flipped, wrong key, revoked key, other site, older versions."""

from __future__ import annotations

import json
import stat
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from appliance.cli import main
from appliance.updates.bundle import Target, pack, verify
from appliance.updates.errors import BundleRefused
from appliance.updates.keys import TrustStore, revoke
from tests.updates.conftest import SITE, make_office

PAYLOAD = json.dumps({"frame_id": "W1", "components": [1, 2, 3]}).encode() * 4


def test_signed_bundle_verifies_and_gives_back_the_payload(office):
    data = office.sign(PAYLOAD, version="3")
    v = verify(data, TrustStore.load(office.keys_dir), site=SITE)
    assert v.manifest.kind == "design" and v.manifest.version == "3"
    assert v.data("design") == PAYLOAD and v.manifest.key_id == office.kid


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_every_flipped_byte_is_refused(office, data):
    bundle = bytearray(office.sign(PAYLOAD))
    trust = TrustStore.load(office.keys_dir)
    where = data.draw(st.integers(0, len(bundle) - 1), label="offset")
    mask = data.draw(st.integers(1, 255), label="xor")
    bundle[where] ^= mask
    with pytest.raises(BundleRefused):
        verify(bytes(bundle), trust, site=SITE)


def test_cut_and_padded_bundles_are_refused(office):
    bundle = office.sign(PAYLOAD)
    trust = TrustStore.load(office.keys_dir)
    for bad in (bundle[:-1], bundle[: len(bundle) // 2], bundle + b"\0", b"", b"FWB1"):
        with pytest.raises(BundleRefused) as err:
            verify(bad, trust, site=SITE)
        assert err.value.reason in ("tampered", "malformed")


def test_payload_flip_is_called_tampered(office):
    bundle = bytearray(office.sign(PAYLOAD))
    bundle[-3] ^= 1
    with pytest.raises(BundleRefused) as err:
        verify(bytes(bundle), TrustStore.load(office.keys_dir), site=SITE)
    assert err.value.reason == "tampered" and "SHA-256" in err.value.one_line()


def test_unsigned_bundle_is_refused(office):
    bundle = pack(None, "design", "2", Target(site=SITE), [("w.json", "design", PAYLOAD)])
    with pytest.raises(BundleRefused) as err:
        verify(bundle, TrustStore.load(office.keys_dir), site=SITE)
    assert err.value.reason == "unsigned"


def test_wrong_key_is_refused(office, tmp_path):
    other = make_office(tmp_path)
    with pytest.raises(BundleRefused) as err:
        verify(other.sign(PAYLOAD), TrustStore.load(office.keys_dir), site=SITE)
    assert err.value.reason == "wrong_key"


def test_revoked_key_is_refused(tmp_path):
    office = make_office(tmp_path)
    bundle = office.sign(PAYLOAD)
    verify(bundle, TrustStore.load(office.keys_dir), site=SITE)
    revoke(office.keys_dir, office.kid)
    with pytest.raises(BundleRefused) as err:
        verify(bundle, TrustStore.load(office.keys_dir), site=SITE)
    assert err.value.reason == "revoked_key"


def test_other_site_is_refused_and_fleet_is_accepted(office):
    trust = TrustStore.load(office.keys_dir)
    with pytest.raises(BundleRefused) as err:
        verify(office.sign(PAYLOAD, site="site-b"), trust, site=SITE)
    assert err.value.reason == "other_site"
    fleet = office.sign(PAYLOAD, site=None, fleet="north")
    assert verify(fleet, trust, site=SITE, fleet="north").manifest.target.fleet == "north"
    with pytest.raises(BundleRefused):
        verify(fleet, trust, site=SITE, fleet="south")


def test_replayed_older_version_is_refused(office):
    trust = TrustStore.load(office.keys_dir)
    for version in ("4", "3.9", "4.0"):
        with pytest.raises(BundleRefused) as err:
            verify(office.sign(PAYLOAD, version=version), trust, site=SITE,
                   installed={"design": "4"})
        assert err.value.reason == "older"
    assert verify(office.sign(PAYLOAD, version="4.1"), trust, site=SITE,
                  installed={"design": "4"}).manifest.version == "4.1"


@dataclass
class Ran:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def _cli(capsys):
    """The CLI's main() in this process (the same code the console script runs)."""
    def run(*args: str) -> Ran:
        code = main(["bundle", *args])
        out = capsys.readouterr()
        return Ran(code, out.out, out.err)
    return run


def test_cli_keygen_create_verify(tmp_path, _cli):
    keys = tmp_path / "k"
    assert _cli("keygen", "--out", str(keys)).returncode == 0
    assert stat.S_IMODE((keys / "office.key").stat().st_mode) == 0o600
    assert _cli("keygen", "--out", str(keys)).returncode == 2  # never overwrites a key
    design = tmp_path / "wall.dxf"
    design.write_bytes(b"0\nSECTION\n")
    out = tmp_path / "w.fwb"
    made = _cli("create", "--key", str(keys / "office.key"), "--design", str(design),
                "--version", "7", "--site", SITE, "--out", str(out))
    assert made.returncode == 0, made.stderr
    ok = _cli("verify", str(out), "--pub", str(keys / "office.pub"), "--site", SITE)
    assert ok.returncode == 0, ok.stderr
    manifest = json.loads(ok.stdout)
    assert manifest["version"] == "7" and manifest["files"][0]["name"] == "wall.dxf"
    other = _cli("verify", str(out), "--pub", str(keys / "office.pub"), "--site", "elsewhere")
    assert other.returncode == 2 and "Traceback" not in other.stderr
    assert len(other.stderr.strip().splitlines()) == 1 and "other_site" in other.stderr
    raw = bytearray(out.read_bytes())
    raw[len(raw) // 2] ^= 0x40
    out.write_bytes(bytes(raw))
    bad = _cli("verify", str(out), "--pub", str(keys / "office.pub"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
