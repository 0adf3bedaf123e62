"""A 2x4 frame whose design says 2x6: `framewright state` and the service loop raise the
lumber-mismatch attention instead of silently reporting the frame absent.

The frame is synthetic: the simulator renders the reference wall imported as 2x4 (its z
ranges), perception runs with the same wall imported as 2x6 (the design)."""

from __future__ import annotations

import json

import pytest

from appliance.camera.frame import write_frame_dir
from appliance.design.importer import import_design
from appliance.design.model import save_design
from appliance.perception.model import ComponentEvidence
from appliance.state.lumber import check_lumber
from tests.conftest import REPO

REFERENCE = REPO / "configs" / "designs" / "reference-frame.dxf"


@pytest.fixture(scope="module")
def built_2x4(tmp_path_factory):
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import SceneSpec

    root = tmp_path_factory.mktemp("lumber")
    as_2x4, as_2x6 = import_design(REFERENCE, lumber="2x4"), import_design(REFERENCE)
    write_frame_dir(render_frame(as_2x4, as_2x4.ids(), SceneSpec(seed=3)), root / "frames" / "f0")
    save_design(as_2x6, root / "design_2x6.json")
    return root


def test_state_command_raises_the_lumber_attention(built_2x4, capsys):
    from appliance.cli import main

    out = built_2x4 / "state"
    code = main(["state", "--design", str(built_2x4 / "design_2x6.json"),
                 "--frame", str(built_2x4 / "frames" / "f0"), "--out", str(out)])
    assert code == 0
    err = capsys.readouterr().err
    assert "the design says 5.5 in: is the lumber size right?" in err
    assert "members stand 3." in err and "2x4" in err
    state = json.loads((out / "state.json").read_text())
    assert state["attention"][0]["code"] == "LUMBER_MISMATCH"
    assert 3.2 <= state["attention"][0]["measured_in"] <= 3.7


def test_service_loop_raises_the_attention_once(built_2x4, tmp_path):
    from appliance.agents.base import AgentChain
    from appliance.agents.geometric import GeometricBackend
    from appliance.camera.folder import FolderFrameCamera
    from appliance.camera.settings import FolderCamera
    from appliance.design.model import load_design
    from appliance.service.estimator import PipelineEstimator
    from appliance.service.led import VirtualLed
    from appliance.service.loop import ServiceLoop
    from appliance.state.store import Store
    from tests.service.conftest import make_config
    from tests.service.stages import build_test_services

    design = load_design(built_2x4 / "design_2x6.json")
    config = make_config(tmp_path)
    store = Store(config.service.store)
    version = store.add_design(design.model_dump(mode="json"), "test")
    services = build_test_services(config, design)
    services.camera = FolderFrameCamera(FolderCamera(path=built_2x4 / "frames", loop=True))
    services.camera.open()
    services.estimator = PipelineEstimator(design, config, AgentChain([GeometricBackend()]))
    loop = ServiceLoop(config.service, store, services, version, VirtualLed())
    for _ in range(2):
        loop.cycle()
    assert "is the lumber size right?" in loop.health.attention["lumber"]
    assert loop.health.overall() == "attention"
    events = [e for e in store.events() if "lumber size" in e["message"]]
    assert len(events) == 1 and events[0]["severity"] == "attention"


def _ev(cid: str, h: float | None) -> ComponentEvidence:
    return ComponentEvidence(component_id=cid, pixels=100, height_in=h)


def test_check_needs_consistent_heights_and_enough_members():
    design = import_design(REFERENCE)
    studs = [c.component_id for c in design.components if c.type == "stud"]
    assert check_lumber(design, [_ev(s, 3.5) for s in studs[:2]]) is None  # too few
    mixed = [_ev(s, h) for s, h in zip(studs, [3.5, 5.5, 3.5, 5.5, 5.4, 5.5, 3.6, 5.5, 5.5],
                                        strict=True)]
    assert not check_lumber(design, mixed).mismatch  # a few low ones are not the wall
    absent = [_ev(s, 0.1) for s in studs]
    assert check_lumber(design, absent) is None  # nothing stands: absent, not mis-sized
    low = [_ev(s, 3.5 + 0.05 * (i % 3)) for i, s in enumerate(studs)]
    found = check_lumber(design, low)
    assert found.mismatch and found.measured_in == pytest.approx(3.5, abs=0.1)


@pytest.mark.slow
def test_framewright_run_raises_the_attention_on_its_health(built_2x4, tmp_path):
    import subprocess
    import sys
    import time

    import httpx

    site = tmp_path / "site.yaml"
    site.write_text(f"""
site_name: lumber check
design: {built_2x4 / 'design_2x6.json'}
camera: {{type: folder, path: {built_2x4 / 'frames'}, loop: true}}
service:
  loop_hz: 5
  store: {tmp_path / 'fw.db'}
  usb: {{enabled: false}}
  sim_crew: {{enabled: false}}
""")
    proc = subprocess.Popen([sys.executable, "-m", "appliance.cli", "run", "--config", str(site),
                             "--port", "0", "--quiet"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        url = next(line.split(": ", 1)[1].strip() for line in proc.stdout
                   if line.startswith("status page: "))
        deadline, attention = time.monotonic() + 90, {}
        with httpx.Client(base_url=url, timeout=10, trust_env=False) as client:
            while time.monotonic() < deadline and "lumber" not in attention:
                attention = client.get("/health").json().get("attention", {})
                time.sleep(0.2)
        assert "the design says 5.5 in: is the lumber size right?" in attention["lumber"]
    finally:
        proc.terminate()
        proc.wait(timeout=30)
