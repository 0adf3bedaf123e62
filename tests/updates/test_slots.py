"""Software updates: a signed bundle holding a real .deb (built with dpkg-deb) goes through
the service's spool to root's updater, which re-verifies it and unpacks it into an inactive
slot; a switch writes the trial state before `current` moves; a release is marked good on
software health only (the loop ran, the parts up before are up again; a pending design does
not count), and one that does not get there is rolled back: by its boot counter (the service
as a real process under a systemd-like restart loop) or by its deadline. The floor refuses
older software, also on accept."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from appliance.updates.bundle import Target, pack, verify
from appliance.updates.errors import BundleRefused, DowngradeRefused, SlotError
from appliance.updates.keys import TrustStore, load_private
from appliance.updates.keysets import load_trust
from appliance.updates.ledger import Ledger
from appliance.updates.service import record_rollback
from appliance.updates.settings import UpdateSettings
from appliance.updates.slots import Slots
from appliance.updates.spool import Box, apply, root_keysets
from appliance.updates.staging import Updates
from tests.updates.conftest import SITE

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("dpkg-deb") is None, reason="needs dpkg-deb")

#: the release's service: a real process that runs three loop cycles with a design waiting
#: for the crew (attention) and reports its software health through the spool
SERVICE = """\
import sys
from appliance.service.health import Health
from appliance.updates.service import SoftwareTrial
from appliance.updates.slots import Slots
from appliance.updates.spool import Spool
slots = Slots(sys.argv[1], good_after_cycles=3)
health = Health()
health.booting = False
health.ok("store"); health.ok("design")
health.raise_attention("update-pending", "design version 7 waits for the crew to accept it")
{camera}
trial = SoftwareTrial(slots, Spool(sys.argv[2]), lambda *a, **k: None)
for _ in range(3):
    trial.after_cycle(health)
print("READY", slots.current(), "asked" if trial.asked else "not asked")
"""
GOOD = SERVICE.format(camera='health.ok("camera")')
NO_CAMERA = SERVICE.format(camera='health.down("camera", "no RealSense found")')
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
    out = root / f"framewright_{version}_{package}_all.deb"
    subprocess.run(["dpkg-deb", "--build", "--root-owner-group", str(tree), str(out)],
                   check=True, capture_output=True)
    return out


def package_bundle(office, deb: Path, version: str) -> bytes:
    return pack(load_private(office.software), "package", version, Target(site=SITE),
                [(deb.name, "package", deb.read_bytes())])


class Root:
    """Root's side of the box in a test: the updater as framewright-updater.path starts it."""

    def __init__(self, slots: Slots, updates: Updates, office) -> None:
        self.slots, self.updates = slots, updates
        self.box = Box(lambda: load_trust(office.keys_dir, root_keysets(slots)), SITE,
                       None, None)
        self.restarts: list[str] = []

    def updater(self) -> list[str]:
        return apply(self.updates.spool.folder, self.slots, self.box, self.restarts.append)

    def supervise(self, starts: int = 6) -> list[int]:
        """What systemd does with Restart=on-failure: ExecStartPre=+ boot, then ExecStart=;
        the updater runs when the spool is not empty."""
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        codes = []
        for _ in range(starts):
            subprocess.run([sys.executable, "-m", "appliance.cli", "update", "boot", "--prefix",
                            str(self.slots.prefix), "--max-boots", "2"], cwd=REPO, env=env,
                           check=True, capture_output=True)
            run = subprocess.run([sys.executable, str(self.slots.prefix / "current/bin/service.py"),
                                  str(self.slots.prefix), str(self.updates.spool.folder)],
                                 cwd=REPO, env=env, capture_output=True, text=True)
            codes.append(run.returncode)
            self.updater()
            if run.returncode == 0:
                break
        return codes

    def offer(self, office, tmp_path: Path, version: str, service: str = GOOD) -> int:
        """A software bundle received by the service and unpacked by root: its ledger entry."""
        deb = build_deb(tmp_path / version, version, service)
        staged = self.updates.receive(package_bundle(office, deb, version), f"usb:{version}.fwb")
        assert staged.entry.kind == "package" and staged.entry.status == "pending"
        assert self.updater() == [f"install-{staged.entry.bundle_sha256[:16]}.fwb: installed "
                                  f"release {version}"]
        return staged.entry.id

    def accept(self, entry_id: int, who: str = "pin session 1", **kw) -> None:
        self.updates.accept(entry_id, who, **kw)
        self.updates.safe_point(idle=False)
        self.updater()

    def good(self, entry_id: int) -> None:
        """Accepted, and reported healthy by the service (as the healthy-candidate test)."""
        self.accept(entry_id)
        version = self.updates.ledger.get(entry_id).version
        self.updates.spool.request("good", version)
        assert self.updater()[0].endswith(f"release {version} marked good; floor {version}")


@pytest.fixture
def box(tmp_path, office):
    prefix = tmp_path / "opt"
    slots = Slots(prefix, max_boots=2, deadline_s=60, good_after_cycles=3)
    first = build_deb(tmp_path, "1.0", GOOD)
    updates = Updates(UpdateSettings(keys_dir=office.keys_dir), Ledger(tmp_path / "fw.db"),
                      site=SITE, event=lambda *a, **k: None)
    updates.slots = slots
    updates.up_parts = lambda: ["camera", "design", "store"]
    slots.install(verify(package_bundle(office, first, "1.0"), TrustStore.load(office.keys_dir)))
    slots.adopt("1.0")
    return Root(slots, updates, office)


def test_new_release_that_fails_to_start_is_rolled_back_by_its_boot_counter(box, tmp_path,
                                                                            office):
    slots = box.slots
    entry = box.offer(office, tmp_path, "2.0", BROKEN)
    assert slots.current() == "1.0" and slots.versions() == ["1.0", "2.0"]  # inactive slot
    box.accept(entry)
    assert box.restarts == ["2.0"] and os.readlink(slots.current_link) == "releases/2.0"
    assert box.supervise() == [1, 1, 0]  # two failed starts of 2.0, then 1.0 again
    state = slots.state()
    assert slots.current() == "1.0" and state.good == "1.0" and state.trying is None
    assert state.last_rollback.startswith("2.0: did not become healthy in 2 starts")
    record_rollback(box.updates, slots)  # the service, started again, writes it down once
    record_rollback(box.updates, slots)
    rows = [e for e in box.updates.ledger.entries() if e.kind == "package"]
    assert [(e.version, e.status) for e in rows] == [("2.0", "refused")]
    assert "rolled back: did not become healthy in 2 starts" in rows[0].problem


def test_healthy_candidate_with_a_pending_design_stays_and_raises_the_floor(box, tmp_path,
                                                                           office):
    slots = box.slots
    box.accept(box.offer(office, tmp_path, "2.1"))
    assert slots.state().expect_up == ["camera", "design", "store"]
    assert box.supervise() == [0]  # 3 cycles with a design waiting for the crew: still good
    state = slots.state()
    assert state.good == "2.1" and state.trying is None and slots.current() == "2.1"
    assert slots.floor() == "2.1"
    from appliance.updates.service import SoftwareTrial

    seen = SoftwareTrial(slots, box.updates.spool, lambda *a, **k: None,
                         box.updates.software_good)
    seen.version, seen.asked = "2.1", True  # the running service, once root has answered
    seen.after_cycle(None)
    assert box.updates.ledger.active("package").good_at is not None
    with pytest.raises(BundleRefused) as err:  # replaying an older release
        box.updates.receive(package_bundle(office, build_deb(tmp_path / "o", "1.5", GOOD), "1.5"),
                            "usb:old.fwb")
    assert err.value.reason == "older"
    other = build_deb(tmp_path / "x", "3.0", GOOD, package="something-else")
    box.updates.receive(package_bundle(office, other, "3.0"), "usb:x.fwb")
    assert "is not framewright" in box.updater()[0]
    assert slots.versions() == ["1.0", "2.1"]  # nothing half-installed is left


def test_unhealthy_candidate_is_rolled_back_at_its_deadline(box, tmp_path, office):
    slots = box.slots
    box.accept(box.offer(office, tmp_path, "2.2", NO_CAMERA))
    assert box.supervise() == [0]  # it runs, but the camera that was up is not: never good
    state = slots.state()
    assert state.trying == "2.2" and state.good == "1.0"
    state.deadline = 0.0  # the deadline has passed
    slots._save(state)
    assert box.supervise(1) == [0]  # the next start: the boot counter rolls back first
    assert slots.current() == "1.0" and slots.state().trying is None
    assert "not healthy before its deadline" in slots.state().last_rollback


def test_the_trial_state_is_written_before_current_moves_and_a_cut_switch_rolls_back(
        box, tmp_path, office, monkeypatch):
    slots = box.slots
    entry = box.offer(office, tmp_path, "2.3", BROKEN)
    seen = []
    point = Slots._point

    def power_cut(self, version):
        seen.append(self.state().trying)  # durable before the link moves
        raise SystemExit("power cut")

    monkeypatch.setattr(Slots, "_point", power_cut)
    with pytest.raises(SystemExit):
        slots.switch("2.3")
    monkeypatch.setattr(Slots, "_point", point)
    assert seen == ["2.3"] and slots.current() == "1.0" and slots.state().trying == "2.3"
    assert box.supervise() == [1, 1, 0]  # boot finishes the switch; the trial rolls it back
    assert slots.current() == "1.0" and slots.state().last_rollback.startswith("2.3: ")
    assert box.updates.ledger.get(entry).status == "pending"


def test_older_software_is_refused_on_accept_unless_the_crew_names_it(box, tmp_path, office):
    slots = box.slots
    old = box.offer(office, tmp_path, "2.0")
    box.good(old)
    box.good(box.offer(office, tmp_path, "3.0"))
    assert slots.floor() == "3.0"
    with pytest.raises(DowngradeRefused, match="older than the floor 3.0"):
        box.updates.accept(old, "pin session 2")  # still present, inactive: not a way back
    box.updates.spool.request("switch", "2.0", who="a forged request")  # the service lying
    assert "older than the software floor 3.0" in box.updater()[0]
    assert slots.current() == "3.0"
    box.accept(old, "pin session 2", downgrade="2.0")
    state = slots.state()
    assert slots.current() == "2.0" and state.downgrade_by == "pin session 2"
    assert box.updates.ledger.get(old).accepted_by == "pin session 2 (downgrade to 2.0)"
    assert slots.state_file.stat().st_mode & 0o777 == 0o644  # root writes it, all read


def test_rollback_command_for_systemd_on_failure(box, tmp_path, office, capsys):
    slots = box.slots
    box.accept(box.offer(office, tmp_path, "2.3", BROKEN))
    assert slots.current() == "2.3"
    from appliance.cli import main

    assert main(["update", "rollback", "--prefix", str(slots.prefix), "--reason",
                 "start limit hit"]) == 0
    assert "rolled back to 1.0" in capsys.readouterr().out
    assert slots.current() == "1.0" and slots.state().last_rollback == "2.3: start limit hit"


def test_a_link_planted_in_the_spool_is_never_followed(box, tmp_path):
    secret = tmp_path / "root-only"
    secret.write_text("not for the service")
    spool = box.updates.spool.folder
    spool.mkdir(parents=True, exist_ok=True)
    (spool / "request-1.json").symlink_to(secret)
    assert box.updater() == [] and secret.exists() and not any(spool.iterdir())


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


def test_a_boot_counter_that_cannot_count_fails_the_start(box):
    box.slots.state_file.write_text("{not json")  # ExecStartPre=+ has no "-": the start fails
    run = subprocess.run([sys.executable, "-m", "appliance.cli", "update", "boot", "--prefix",
                          str(box.slots.prefix)], cwd=REPO, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert run.returncode == 1 and "unreadable slot state" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_a_revocation_root_keeps_is_not_undone_by_the_service_deleting_its_copy(
        box, tmp_path, office):
    import shutil as sh

    from appliance.updates.keys import key_id, keygen
    from appliance.updates.keysets import key_list_bytes

    old_kid = key_id(load_private(office.software).public_key()).hex()
    new_key, new_pub, _ = keygen(tmp_path / "new", "software")
    keys = pack(load_private(office.root), "keys", "1", Target(site=SITE),
                [("keys.json", "keys", key_list_bytes([("software", new_pub)], [old_kid]))])
    box.updates.receive(keys, "usb:keys.fwb")
    assert "key list version 1 in force for root" in box.updater()[0]
    sh.rmtree(box.updates.keysets)  # code running as the service deletes its own copy
    deb = build_deb(tmp_path / "r", "4.0", GOOD)
    stale = package_bundle(office, deb, "4.0")  # signed by the revoked software key
    box.updates.spool.install(stale, "0" * 64)  # dropped straight into the spool
    assert "refused (revoked_key)" in box.updater()[0]
    fresh = pack(load_private(new_key), "package", "4.0", Target(site=SITE),
                 [(deb.name, "package", deb.read_bytes())])
    box.updates.spool.install(fresh, "1" * 64)
    assert box.updater()[0].endswith("installed release 4.0")


def test_over_http_an_older_release_is_409_unless_the_downgrade_names_it(box, tmp_path,
                                                                         office):
    import httpx
    from fastapi import FastAPI, HTTPException

    from appliance.service.runner import start_http
    from appliance.updates.http import update_routes

    old = box.offer(office, tmp_path, "2.0")
    box.good(old)
    box.good(box.offer(office, tmp_path, "3.0"))
    app = FastAPI()
    app.include_router(update_routes(box.updates, [], lambda: "pin session 4",
                                     lambda code, msg: HTTPException(code, msg)))
    http = start_http(app, "127.0.0.1", 0)
    try:
        refused = httpx.post(f"{http.url}updates/{old}/accept")
        assert refused.status_code == 409 and "older than the floor 3.0" in refused.text
        wrong = httpx.post(f"{http.url}updates/{old}/accept", params={"downgrade": "2.5"})
        assert wrong.status_code == 409
        named = httpx.post(f"{http.url}updates/{old}/accept", params={"downgrade": "2.0"})
        assert named.status_code == 202 and named.json()["downgrade"] == "2.0"
    finally:
        http.stop()
    box.updates.safe_point(idle=False)
    box.updater()
    assert box.slots.current() == "2.0" and box.slots.state().downgrade_by == "pin session 4"


def test_root_rolls_back_a_silent_candidate_past_its_deadline_without_being_asked(
        box, tmp_path, office):
    box.accept(box.offer(office, tmp_path, "2.4"))  # it never reports (hangs, say)
    assert box.updater() == [] and box.slots.current() == "2.4"  # the timer: not yet due
    state = box.slots.state()
    state.deadline = 0.0
    box.slots._save(state)
    assert box.updater() == ["release 2.4 past its deadline: rolled back to 1.0"]
    assert box.slots.current() == "1.0" and box.restarts == ["2.4", "1.0"]
