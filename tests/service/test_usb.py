"""USB design updates: stored as a new version only if the file imports cleanly."""

from __future__ import annotations

import json
import shutil

from appliance.design.model import parse_design
from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.service.runner import read_design_file
from appliance.service.usb import DesignWatcher
from appliance.state.store import Store
from tests.conftest import REPO
from tests.fixtures.reference_frame import provisional_design
from tests.service.conftest import make_config
from tests.service.stages import build_test_services


def _setup(tmp_path):
    config = make_config(tmp_path)
    design = provisional_design()
    store = Store(config.service.store)
    version = store.add_design(design.model_dump(mode="json"), "test")
    loop = ServiceLoop(config.service, store, build_test_services(config, design), version,
                       VirtualLed())
    stick = tmp_path / "stick"
    stick.mkdir()

    def switch(new_design, new_version):
        loop.switch_design(build_test_services(config, new_design), new_version)

    watcher = DesignWatcher(stick, 1.0, store, read_design_file, switch, loop.event)
    return loop, store, stick, watcher


def test_bad_dxf_is_rejected_with_an_event_and_nothing_stored_is_lost(tmp_path):
    loop, store, stick, watcher = _setup(tmp_path)
    loop.cycle()
    (stick / "broken.dxf").write_text("0\nSECTION\n2\nNOT A DXF\n")
    assert watcher.poll(force=True) == []
    assert store.count("design_versions") == 1 and loop.design_version == 1
    assert any("rejected" in e["message"] for e in store.events())
    assert watcher.poll(force=True) == []  # the same bad file is not tried again


def test_new_design_on_the_stick_becomes_a_new_version_in_force(tmp_path):
    loop, store, stick, watcher = _setup(tmp_path)
    loop.cycle()
    data = provisional_design().model_dump(mode="json")
    data["frame_id"] = "Frame 2 (no braces)"
    data["components"] = [c for c in data["components"] if c["type"] != "diagonal_brace"]
    parse_design(data, "check")
    (stick / "frame2.json").write_text(json.dumps(data))
    assert watcher.poll(force=True) == [2]
    assert loop.design_version == 2 and len(loop.services.design.ids()) == 25
    assert store.design()[0] == 2
    loop.cycle()
    assert loop.status()["design"] == "Frame 2 (no braces)"


def test_dxf_from_the_stick_is_imported_and_the_same_design_again_stores_nothing(tmp_path):
    loop, store, stick, watcher = _setup(tmp_path)
    shutil.copy(REPO / "configs/designs/reference-frame.dxf", stick / "wall.dxf")
    watcher.poll(force=True)
    version = loop.design_version
    assert len(loop.services.design.ids()) == 27
    shutil.copy(REPO / "configs/designs/reference-frame.dxf", stick / "wall-copy.dxf")
    assert watcher.poll(force=True) == []
    assert loop.design_version == version and store.count("design_versions") == version
    assert any("same design" in e["message"] for e in store.events())
