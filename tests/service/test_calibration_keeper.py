"""The service's pose: calibrated at start, kept while a person covers markers, a bumped
camera recalibrated with attention (the LED shows it), the stored calibration re-applied
after a restart and verified against the first frame."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from appliance.service.calibration import (
    MOVED_KEY,
    POSE_KEY,
    CalibrationKeeper,
    PoseRefused,
    apply_notes,
    frame_pose,
)
from appliance.service.health import Health
from appliance.sim.render import render_frame
from appliance.sim.scene import MarkerCover, random_scene
from appliance.state.store import Store
from appliance.workcell import load_workcell
from tests.sim.test_render import reference_design


@pytest.fixture(scope="module")
def design():
    return reference_design()


def _frame(design, covers=(), bump=False):
    scene = random_scene(81, "indoor")
    if bump:
        cam = scene.camera
        scene = scene.model_copy(update={"camera": cam.model_copy(update={
            "yaw_deg": cam.yaw_deg + 1.2, "tilt_deg": cam.tilt_deg + 0.8})})
    return render_frame(design, design.ids()[:12], scene.model_copy(update={
        "reported_pose": "nominal", "covers": list(covers)}))


@pytest.fixture(scope="module")
def frames(design):
    return {"plain": _frame(design),
            "person": _frame(design, [MarkerCover(marker_id=i, share=1.0) for i in (0, 1, 5, 4)]),
            "bumped": _frame(design, bump=True),
            "hidden": _frame(design, [MarkerCover(marker_id=i, share=1.0) for i in range(6)])}


def _loop(tmp_path):
    events: list[tuple[str, str, str]] = []
    health = Health()
    health.booting = False
    loop = SimpleNamespace(health=health, store=Store(tmp_path / "state.db"), design_version=1,
                           events=events)
    loop.event = lambda kind, severity, message, data=None: events.append((kind, severity, message))
    return loop


def _cycle(keeper, loop, frame):
    ok, notes = frame_pose(keeper, frame.__class__(frame.color, frame.depth, frame.camera,
                                                   frame.truth))
    apply_notes(loop, notes)
    return ok


def test_keeper_calibrates_keeps_through_a_person_and_flags_a_bumped_camera(design, frames, tmp_path):
    workcell = load_workcell()
    loop = _loop(tmp_path)
    keeper = CalibrationKeeper(workcell, design)
    assert _cycle(keeper, loop, frames["plain"])
    assert loop.store.calibration()["source"] == "start"
    truth = np.asarray(frames["plain"].truth["T_camera_design"])
    assert np.abs(keeper.current.T_camera_design - truth).max() < 0.01
    assert _cycle(keeper, loop, frames["person"]) and keeper.last.source == "cached"
    assert loop.health.overall() == "ok"
    assert _cycle(keeper, loop, frames["bumped"])
    assert keeper.last.source == "markers" and MOVED_KEY in loop.health.attention
    assert loop.health.led_pattern() == "attention"
    assert loop.store.calibration()["source"] == "moved"
    assert any(kind == "camera_moved" for kind, _, _ in loop.events)
    cal = keeper.current
    keeper.adopt_request(cal)  # POST /calibrate: someone looked at it
    assert _cycle(keeper, loop, frames["bumped"]) and MOVED_KEY not in loop.health.attention
    # the camera is back where it was, but no marker shows: neither pose fits the depth
    with pytest.raises(PoseRefused, match="disagrees with the depth"):
        _cycle(keeper, loop, frames["hidden"])


def test_a_restart_reapplies_the_stored_calibration_and_verifies_it(design, frames, tmp_path):
    workcell = load_workcell()
    loop = _loop(tmp_path)
    first = CalibrationKeeper(workcell, design)
    _cycle(first, loop, frames["plain"])
    stored = loop.store.calibration()
    again = CalibrationKeeper(workcell, design)
    again.restore(stored)
    assert _cycle(again, loop, frames["plain"]) and again.last.source == "cached"
    assert loop.store.calibration()["id"] == stored["id"]  # nothing new to store
    assert any("stored calibration fits" in m for _, _, m in loop.events)
    moved = CalibrationKeeper(workcell, design)
    moved.restore(stored)
    assert _cycle(moved, loop, frames["bumped"]) and moved.last.source == "markers"
    assert "restart" in loop.health.attention[MOVED_KEY]


def test_no_markers_and_no_calibration_is_flagged_with_the_reason(design, frames, tmp_path):
    loop = _loop(tmp_path)
    keeper = CalibrationKeeper(load_workcell(), design)
    try:
        ok = _cycle(keeper, loop, frames["hidden"])
    except PoseRefused as exc:
        apply_notes(loop, exc.notes)
        ok = False
    assert not ok and POSE_KEY in loop.health.attention
    assert loop.health.led_pattern() == "attention"
