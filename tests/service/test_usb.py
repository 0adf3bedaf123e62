"""USB is only a transport into staging: signed bundles become pending, every mishap is one
clear event, nothing in force changes, and what was seen is remembered across restarts."""

from __future__ import annotations

import json
import shutil

from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.service.usb import MAX_SCAN, BundleWatcher, Seen
from appliance.state.store import Store
from appliance.updates.service import attach
from tests.conftest import REPO
from tests.fixtures.reference_frame import provisional_design
from tests.service.conftest import make_config
from tests.service.stages import build_test_services
from tests.updates.conftest import SITE, make_office
from tests.updates.test_staging import _design_bytes


def _setup(tmp_path, office=None):
    office = office or make_office(tmp_path / "keys")
    stick = tmp_path / "stick"
    stick.mkdir(exist_ok=True)
    config = make_config(tmp_path, usb={"enabled": True, "mount_dir": str(stick), "poll_s": 0.1},
                         updates={"keys_dir": str(office.keys_dir), "good_after_cycles": 2})
    config.site_name = SITE
    design = provisional_design()
    store = Store(config.service.store)
    found = store.design()
    version = found[0] if found else store.add_design(design.model_dump(mode="json"), "test")
    loop = ServiceLoop(config.service, store, build_test_services(config, design), version,
                       VirtualLed())
    hooks = attach(config, tmp_path, lambda c, d, b: build_test_services(c, d), loop)
    watcher = BundleWatcher(stick, 0.1, hooks.updates, loop.event)
    return loop, hooks, watcher, stick, office


def _poll(watcher, n=2):
    out = []
    for _ in range(n):  # a file is handled once it is settled: seen alike by two polls
        out += watcher.poll(force=True)
    return out


def _messages(loop):
    return [e["message"] for e in loop.store.events()]


def test_stick_bundle_is_pending_until_accepted_then_active_then_good(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    loop.cycle()
    (stick / "w2.fwb").write_bytes(office.sign(_design_bytes("W2"), "2"))
    assert watcher.poll(force=True) == []  # first sight: wait until the copy has settled
    [entry_id] = watcher.poll(force=True)
    hooks.between()
    assert loop.design_version == 1 and "update-pending" in loop.health.attention
    assert loop.led.pattern != "running" or loop.health.overall() == "attention"
    hooks.updates.accept(entry_id, "session")
    hooks.between()
    assert loop.services.design.frame_id == "W2" and loop.design_version == 2
    for _ in range(2):
        loop.cycle()
        hooks.after_cycle()
    assert hooks.updates.ledger.get(entry_id).good_at is not None


def test_legacy_design_file_is_refused_as_unsigned_once(tmp_path):
    loop, hooks, watcher, stick, _ = _setup(tmp_path)
    shutil.copy(REPO / "configs/designs/reference-frame.dxf", stick / "wall.dxf")
    _poll(watcher, 3)
    refused = [m for m in _messages(loop) if "unsigned" in m]
    assert len(refused) == 1 and "wall.dxf" in refused[0] and "1 files" in refused[0]
    assert loop.store.count("design_versions") == 1 and "update-refused" in loop.health.attention


def test_two_bundles_are_staged_oldest_first(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    (stick / "a.fwb").write_bytes(office.sign(_design_bytes("W4"), "4"))
    (stick / "b.fwb").write_bytes(office.sign(_design_bytes("W3"), "3"))
    assert len(_poll(watcher)) == 2
    versions = [e.version for e in hooks.updates.ledger.by_status("pending")]
    assert versions == ["3", "4"]


def test_same_bundle_reinserted_and_after_restart_is_not_staged_again(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    (stick / "w.fwb").write_bytes(office.sign(_design_bytes("W5"), "5"))
    assert len(_poll(watcher)) == 1
    shutil.move(stick, tmp_path / "pulled")
    watcher.poll(force=True)
    shutil.move(tmp_path / "pulled", stick)
    assert _poll(watcher) == []
    assert any("seen before" in m for m in _messages(loop))
    loop.shutdown()
    loop2, hooks2, watcher2, _, _ = _setup(tmp_path, office)
    assert _poll(watcher2) == [] and len(hooks2.updates.ledger.by_status("pending")) == 1


def test_half_written_bundle_is_refused_then_the_finished_copy_is_staged(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    bundle = office.sign(_design_bytes("W6"), "6")
    (stick / "w.fwb").write_bytes(bundle[: len(bundle) // 2])
    assert _poll(watcher) == []
    assert any("cut short" in m or "do not fit" in m for m in _messages(loop))
    (stick / "w.fwb").write_bytes(bundle)
    assert len(_poll(watcher)) == 1


def test_huge_file_is_refused_from_its_size_and_many_files_do_not_crash(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    with (stick / "huge.fwb").open("wb") as f:
        f.truncate(2 * 1024**3)  # a sparse 2 GB file: never read
    many = stick / "photos"
    many.mkdir()
    for i in range(MAX_SCAN + 50):
        (many / f"{i}.json").touch()
    _poll(watcher)
    messages = _messages(loop)
    assert any("huge.fwb" in m and "too_large" in m for m in messages)
    assert any(f"more than {MAX_SCAN} files" in m for m in messages)
    assert sum("unsigned" in m for m in messages) <= 2  # one line, not one per file


def test_stick_pulled_mid_read_is_an_event_and_tried_again(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    gone = stick / "gone.fwb"
    assert watcher._look(gone, Seen(100, 1)) is None
    assert any("was it pulled" in m for m in _messages(loop))
    gone.write_bytes(office.sign(_design_bytes("W7"), "7"))
    assert len(_poll(watcher)) == 1


def test_rollback_restores_the_previous_design_and_the_plan_follows_it(tmp_path):
    loop, hooks, watcher, stick, office = _setup(tmp_path)
    loop.cycle()
    before = {a["component_id"] for a in loop.plan_json["assignments"]}
    design = json.loads(_design_bytes("W9", drop_last=0))
    design["components"] = [c for c in design["components"] if c["type"] != "bottom_plate"]
    ids = {c["component_id"] for c in design["components"]}
    for c in design["components"]:
        for key in ("prerequisites", "connected_to"):
            c["topology"][key] = [r for r in c["topology"][key] if r in ids]
    staged = hooks.updates.receive(office.sign(json.dumps(design).encode(), "9"), "usb:w9")
    hooks.updates.accept(staged.entry.id, "pin")
    hooks.between()
    loop.cycle()
    planned = {a["component_id"] for a in loop.plan_json["assignments"]}
    assert loop.services.design.frame_id == "W9" and planned and "bottom_plate" not in planned
    hooks.updates.rollback("pin")
    hooks.between()
    loop.cycle()
    assert loop.services.design.frame_id == provisional_design().frame_id
    assert {a["component_id"] for a in loop.plan_json["assignments"]} == before
    assert loop.store.design()[1]["frame_id"] == provisional_design().frame_id  # in force on restart
