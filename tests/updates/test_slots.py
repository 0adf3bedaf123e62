"""Software updates: a signed bundle holding a real .deb (built with dpkg-deb) is installed into
an inactive slot, `current` switches atomically, and a release that does not become healthy
is rolled back: by its boot counter (the service as a real process under a systemd-like
restart loop) or by its deadline."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appliance.updates.bundle import Target, pack
from appliance.updates.errors import BundleRefused, SlotError
from appliance.updates.keys import load_private
from appliance.updates.ledger import Ledger
from appliance.updates.settings import UpdateSettings
from appliance.updates.slots import Slots
from appliance.updates.staging import Updates
from tests.updates.conftest import SITE

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("dpkg-deb") is None, reason="needs dpkg-deb")

#: the release's service: a real process that counts healthy cycles, or fails to start
GOOD = """\
import sys
from appliance.updates.slots import Slots
slots = Slots(sys.argv[1], good_after_cycles=3)
for _ in range(3):
    slots.healthy_cycle()
print("READY", slots.current())
"""
BROKEN = "import sys\nprint('cannot start: missing module', file=sys.stderr)\nsys.exit(1)\n"


def build_deb(root: Path, version: str, service: str, package: str = "framewright",
              files: dict[str, bytes] | None = None) -> Path:
    """A tiny real Debian package: opt/framewright/bin/service.py, a VERSION file and FILES."""
    tree = root / f"deb-{version}"
    (tree / "DEBIAN").mkdir(parents=True)
    (tree / "DEBIAN/control").write_text(
        f"Package: {package}\nVersion: {version}\nArchitecture: all\n"
        "Maintainer: Framewright <ops@example.invalid>\nDescription: test release\n")
    app = tree / "opt/framewright"
    (app / "bin").mkdir(parents=True)
    (app / "bin/service.py").write_text(service)
    (app / "VERSION").write_text(version)
    for name, data in (files or {}).items():
        (app / name).parent.mkdir(parents=True, exist_ok=True)
        (app / name).write_bytes(data)
    out = root / f"framewright_{version}_all.deb"
    subprocess.run(["dpkg-deb", "--build", "--root-owner-group", str(tree), str(out)],
                   check=True, capture_output=True)
    return out


def package_bundle(office, deb: Path, version: str) -> bytes:
    return pack(load_private(office.key_path), "package", version, Target(site=SITE),
                [(deb.name, "package", deb.read_bytes())])


@pytest.fixture
def box(tmp_path, office):
    prefix = tmp_path / "opt"
    slots = Slots(prefix, max_boots=2, deadline_s=60, good_after_cycles=3)
    first = build_deb(tmp_path, "1.0", GOOD)
    updates = Updates(UpdateSettings(keys_dir=office.keys_dir), Ledger(tmp_path / "fw.db"),
                      site=SITE, event=lambda *a, **k: None)
    updates.slots = slots
    restarts: list[str] = []
    updates.restart = restarts.append
    from appliance.updates.bundle import verify
    from appliance.updates.keys import TrustStore

    slots.install(verify(package_bundle(office, first, "1.0"), TrustStore.load(office.keys_dir)))
    slots.adopt("1.0")
    return slots, updates, restarts


def _supervise(prefix: Path, starts: int = 6) -> list[int]:
    """What systemd does with Restart=on-failure: ExecStartPre= boot, then ExecStart=."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    codes = []
    for _ in range(starts):
        subprocess.run([sys.executable, "-m", "appliance.cli", "update", "boot", "--prefix",
                        str(prefix), "--max-boots", "2"], cwd=REPO, env=env, check=True,
                       capture_output=True)
        run = subprocess.run([sys.executable, str(prefix / "current/bin/service.py"),
                              str(prefix)], cwd=REPO, env=env, capture_output=True, text=True)
        codes.append(run.returncode)
        if run.returncode == 0:
            break
    return codes


def test_new_release_that_fails_to_start_is_rolled_back_by_its_boot_counter(box, tmp_path,
                                                                            office):
    slots, updates, restarts = box
    broken = build_deb(tmp_path, "2.0", BROKEN)
    staged = updates.receive(package_bundle(office, broken, "2.0"), "usb:sw.fwb")
    assert staged.entry.kind == "package" and staged.entry.status == "pending"
    assert slots.current() == "1.0" and slots.versions() == ["1.0", "2.0"]  # inactive slot
    updates.accept(staged.entry.id, "pin session 1")
    updates.safe_point(idle=False)
    assert restarts == ["2.0"] and slots.current() == "2.0"
    assert os.readlink(slots.current_link) == "releases/2.0"
    codes = _supervise(slots.prefix)
    assert codes == [1, 1, 0]  # two failed starts of 2.0, then 1.0 again
    state = slots.state()
    assert slots.current() == "1.0" and state.good == "1.0" and state.trying is None
    assert state.last_rollback.startswith("2.0: did not become healthy in 2 starts")


def test_healthy_release_is_marked_good_and_older_or_foreign_packages_are_refused(box, tmp_path,
                                                                                 office):
    slots, updates, restarts = box
    good = build_deb(tmp_path, "2.1", GOOD)
    staged = updates.receive(package_bundle(office, good, "2.1"), "mqtt:fleet/sw")
    updates.accept(staged.entry.id, "token")
    updates.safe_point(idle=False)
    assert _supervise(slots.prefix) == [0]
    assert slots.state().good == "2.1" and slots.current() == "2.1"
    with pytest.raises(BundleRefused) as err:  # replaying the old release
        updates.receive(package_bundle(office, build_deb(tmp_path / "o", "1.5", GOOD), "1.5"),
                        "usb:old.fwb")
    assert err.value.reason == "older"
    other = build_deb(tmp_path / "x", "3.0", GOOD, package="something-else")
    with pytest.raises(BundleRefused, match="not framewright"):
        updates.receive(package_bundle(office, other, "3.0"), "usb:x.fwb")
    assert slots.versions() == ["1.0", "2.1"]  # nothing half-installed is left


def test_release_past_its_deadline_is_rolled_back(box, tmp_path, office):
    from appliance.updates.service import software_health

    slots, updates, restarts = box
    slow = build_deb(tmp_path, "2.2", GOOD)
    updates.accept(updates.receive(package_bundle(office, slow, "2.2"), "usb:s").entry.id, "pin")
    updates.safe_point(idle=False)
    state = slots.state()
    state.deadline = 0.0  # the deadline has passed
    slots._save(state)
    events: list[str] = []
    software_health(slots, True, lambda kind, sev, msg, *a: events.append(msg), restarts.append)
    assert slots.current() == "1.0" and restarts == ["2.2", "1.0"]
    assert "rolled back to 1.0" in events[0] and slots.state().trying is None


def test_rollback_command_for_systemd_on_failure(box, tmp_path, office, capsys):
    slots, updates, _ = box
    updates.accept(updates.receive(package_bundle(office, build_deb(tmp_path, "2.3", BROKEN),
                                                  "2.3"), "usb:r").entry.id, "pin")
    updates.safe_point(idle=False)
    assert slots.current() == "2.3"
    from appliance.cli import main

    assert main(["update", "rollback", "--prefix", str(slots.prefix), "--reason",
                 "start limit hit"]) == 0
    assert "rolled back to 1.0" in capsys.readouterr().out
    assert slots.current() == "1.0" and slots.state().last_rollback == "2.3: start limit hit"


def tiny_wheel(version: str) -> tuple[str, bytes]:
    """A real wheel of a one-module package `fwtiny` (name, bytes), as pip builds them."""
    import base64
    import hashlib
    import io
    import zipfile

    info = f"fwtiny-{version}.dist-info"
    files = {"fwtiny.py": f"VERSION = {version!r}\n",
             f"{info}/METADATA": f"Metadata-Version: 2.1\nName: fwtiny\nVersion: {version}\n",
             f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\n"
                              "Tag: py3-none-any\n"}
    record = []
    for name, text in files.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(text.encode()).digest()).rstrip(b"=")
        record.append(f"{name},sha256={digest.decode()},{len(text.encode())}")
    files[f"{info}/RECORD"] = "\n".join(record + [f"{info}/RECORD,,"]) + "\n"
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
    return f"fwtiny-{version}-py3-none-any.whl", buf.getvalue()


def release_files(version: str, tamper: bool = False) -> dict[str, bytes]:
    """wheels/ and a requirements.lock pinning them by sha256, as build-deb.sh ships them."""
    import hashlib

    name, data = tiny_wheel(version)
    digest = hashlib.sha256(data + (b"x" if tamper else b"")).hexdigest()
    return {f"wheels/{name}": data,
            "requirements.lock": f"fwtiny=={version} --hash=sha256:{digest}\n".encode()}


def _install(slots: Slots, office, tmp_path: Path, version: str, **files) -> str:
    from appliance.updates.bundle import verify
    from appliance.updates.keys import TrustStore

    deb = build_deb(tmp_path / version, version, GOOD, files=release_files(version, **files))
    return slots.install(verify(package_bundle(office, deb, version),
                                TrustStore.load(office.keys_dir)))


def test_a_release_gets_its_own_venv_from_its_own_wheels_and_a_bad_one_leaves_nothing(
        tmp_path, office):
    slots = Slots(tmp_path / "opt")
    assert _install(slots, office, tmp_path, "1.4") == "1.4"
    python = slots.releases / "1.4/venv/bin/python"
    out = subprocess.run([str(python), "-c", "import fwtiny; print(fwtiny.VERSION)"],
                         capture_output=True, text=True, cwd=tmp_path, check=True)
    assert out.stdout.strip() == "1.4" and (slots.releases / "1.4/venv/.complete").is_file()
    with pytest.raises(BundleRefused, match="its wheels do not install"):
        _install(slots, office, tmp_path, "1.5", tamper=True)  # the lock's hash does not match
    assert slots.versions() == ["1.4"] and sorted(p.name for p in slots.releases.iterdir()) == [
        "1.4"]
    (slots.releases / "1.6").mkdir()  # a venv build cut short: not a release, never current
    (slots.releases / "1.6/requirements.lock").write_text("")
    assert slots.versions() == ["1.4"]
    with pytest.raises(SlotError, match="not installed"):
        slots.switch("1.6")


def test_the_package_postinst_keeps_a_newer_good_update_current(tmp_path):
    slots = Slots(tmp_path / "opt")
    for version in ("1.0", "2.0"):
        (slots.releases / version).mkdir(parents=True)
    assert slots.adopt_package("1.0") == "1.0" and slots.current() == "1.0"
    assert slots.state_file.stat().st_mode & 0o777 == 0o644  # root writes, the service reads
    slots.switch("2.0")
    slots._save(type(slots.state())(good="2.0"))  # 2.0 became good after its healthy cycles
    assert slots.adopt_package("1.0") == "2.0" and slots.current() == "2.0"  # dpkg reinstall
    (slots.releases / "3.0").mkdir()
    assert slots.adopt_package("3.0") == "3.0" and slots.state().good == "3.0"  # an upgrade
