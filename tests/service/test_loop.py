"""The closed loop: faults keep it going, it recovers by itself, it resumes from the store."""

from __future__ import annotations

from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.state.store import Store
from tests.fixtures.reference_frame import provisional_design
from tests.service.conftest import make_config
from tests.service.stages import build_test_services


def _loop(tmp_path, **service):
    config = make_config(tmp_path, **service)
    design = provisional_design()
    store = Store(config.service.store)
    version = store.add_design(design.model_dump(mode="json"), "test")
    return ServiceLoop(config.service, store, build_test_services(config, design), version,
                       VirtualLed()), config


def test_robots_and_crew_build_the_frame_from_an_empty_table_to_done(tmp_path):
    loop, _ = _loop(tmp_path, sim_crew={"enabled": True, "install_every": 5, "seed": 3})
    loop.services.extra["world"].confirm = loop.confirm
    for _ in range(400):
        loop.cycle()
        if loop.done:
            break
    world = loop.services.extra["world"]
    assert loop.done and loop.installed == set(loop.services.design.ids())
    assert world.crew_installs, "the simulated crew installed something"
    assert loop.counters["replans"] >= 1  # crew installs are human events
    assert loop.store.count("states") >= 27 // 2 and loop.store.count("plans") >= 2


def test_camera_gone_degrades_keeps_robots_going_and_recovers(tmp_path):
    loop, _ = _loop(tmp_path, fault_after=2)
    loop.cycle()
    camera = loop.services.camera
    camera.unplugged = True
    ticks = loop.services.executor.ticks
    for _ in range(3):
        loop.cycle()
    assert loop.health.parts["camera"].status == "down"
    assert loop.health.overall() == "degraded" and loop.led.pattern == "degraded"
    assert loop.services.executor.ticks == ticks + 3  # the trees kept ticking
    camera.unplugged = False
    loop.cycle()
    assert loop.health.parts["camera"].status == "ok" and loop.led.pattern == "running"
    kinds = [e["kind"] for e in loop.store.events()]
    assert "fault" in kinds and "recovered" in kinds


def test_cobot_not_answering_is_reported_and_the_loop_goes_on(tmp_path):
    loop, _ = _loop(tmp_path, fault_after=1)
    loop.cycle()
    driver = loop.services.executor.drivers["cobot_1"]
    driver.connected = False  # the cobot stops answering its health query
    loop.cycle()
    assert loop.health.parts["cobots"].status == "down"
    assert loop.robots["robots"]["cobot_1"]["fault"]
    driver.connected = True
    loop.cycle()
    assert loop.health.parts["cobots"].status == "ok"


def test_perception_contradicting_a_confirmation_raises_attention(tmp_path):
    loop, _ = _loop(tmp_path, contradict_cycles=3)
    loop.cycle()
    loop.confirm("bottom_plate", "installed", "tap-contra-01", "pin")
    loop.services.estimator.hidden.add("bottom_plate")  # the camera never sees it
    loop.services.executor.executor.tasks.clear()  # and no robot builds it meanwhile
    for _ in range(2):
        loop.cycle()
        assert "bottom_plate" in loop.installed  # the confirmation outranks perception
    for _ in range(2):
        loop.cycle()
    assert loop.health.overall() == "attention" and loop.led.pattern == "attention"
    assert any(e["kind"] == "attention" for e in loop.store.events())
    assert loop.store.confirmations()[0].status == "contradicted"


def test_the_state_resumes_from_the_store_after_a_restart(tmp_path):
    loop, config = _loop(tmp_path)
    for _ in range(12):
        loop.cycle()
    installed, cycle = set(loop.installed), loop.cycle_no
    loop.confirm("stud_9", "installed", "tap-resume-01", "token")
    loop.store.close()
    store = Store(config.service.store)
    again = ServiceLoop(config.service, store, build_test_services(config, provisional_design()),
                        loop.design_version, VirtualLed())
    again.resume()
    assert again.installed == installed and again.cycle_no == cycle
    assert again.services.extra["world"].built == installed  # the sim table is rebuilt
    assert "stud_9" in again.overlay.active
    again.cycle()
    assert "stud_9" in again.installed


def test_shutdown_halts_the_robots_and_closes_the_store(tmp_path):
    import sqlite3

    import pytest

    loop, _ = _loop(tmp_path)
    loop.cycle()  # the bottom plate's co-pick/move starts on both cobots
    drivers = loop.services.executor.drivers
    assert any(d.history for d in drivers.values())
    loop.shutdown()
    cancelled = [m for d in drivers.values() for kind, m in d.history if kind == "cancel"]
    assert cancelled, "running motions were cancelled"
    assert not any(d.connected for d in drivers.values())
    assert loop.led.pattern == "off"
    with pytest.raises(sqlite3.ProgrammingError):
        loop.store.events()


def test_unwritable_store_is_a_fault_on_the_led_and_the_loop_survives(tmp_path):
    import threading

    loop, _ = _loop(tmp_path)
    loop.cycle()
    loop.store._db.execute("PRAGMA query_only = ON")  # every write now fails, as on a full disk
    stop = threading.Event()
    assert loop.run(stop, max_cycles=2) == 2
    assert loop.health.overall() == "fault" and loop.led.pattern == "fault"
    assert loop.health.as_dict()["parts"]["store"]["status"] == "down"


def test_confirmed_removal_takes_the_member_out_and_replans(tmp_path):
    loop, _ = _loop(tmp_path)
    for _ in range(30):
        loop.cycle()
        if "bottom_plate" in loop.installed:
            break
    assert "bottom_plate" in loop.installed
    replans = loop.counters["replans"]
    loop.confirm("bottom_plate", "removed", "tap-remove-01", "pin")
    loop.cycle()
    assert "bottom_plate" not in loop.installed
    assert loop.frontier == ["bottom_plate"]  # nothing else is admissible without it
    assert loop.counters["replans"] == replans + 1


def test_the_loop_passes_the_robots_progress_to_the_planner(tmp_path):
    loop, _ = _loop(tmp_path)
    planner = loop.services.planner
    seen = []
    update = planner.update

    def spy(*args, **kwargs):
        seen.append(kwargs.get("working"))
        return update(*args, **kwargs)

    planner.update = spy
    for _ in range(4):
        loop.cycle()
    busy = [w for w in seen if w]
    assert busy and all(set(w) <= set(planner.robots) and all(left > 0 for _, left in w.values())
                        for w in busy)
