"""The pose is solved on the box: from the markers, from a cached calibration whose markers
have not moved, or, with no markers, a given pose checked against the depth (refused or
flagged when it cannot be confirmed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from appliance.camera.frame import write_frame_dir
from appliance.cli import main
from appliance.design.model import save_design
from appliance.perception.geometry import INCH, project, rays_to_plane
from appliance.perception.pose import CalibrationCache, PoseRefusedError, PoseSolver
from appliance.sim.dataset import pose_condition
from appliance.sim.render import render_frame
from appliance.sim.scene import MarkerCover, PlacementSpec, random_scene
from appliance.workcell import load_workcell
from tests.sim.test_render import reference_design

ALL_COVERED = [MarkerCover(marker_id=i, share=1.0, kind="rag") for i in range(6)]


@pytest.fixture(scope="module")
def design():
    return reference_design()


@pytest.fixture(scope="module")
def workcell():
    return load_workcell()


def site_frame(design, seed, installed, source="nominal", covers=(), setting="indoor"):
    scene = random_scene(seed, setting, clutter=False)
    scene = scene.model_copy(update=pose_condition(source, np.random.default_rng(seed))
                             | {"placement": PlacementSpec(crew=True), "covers": list(covers)})
    return render_frame(design, installed, scene)


def table_error_in(T, frame) -> float:
    """RMS error (in) over the table of design points seen through T instead of the truth."""
    true = np.asarray(frame.truth["T_camera_design"])
    pts = np.array([[x, y, 0.0] for x in np.linspace(0, 6.1, 6) for y in np.linspace(0, 2.5, 4)])
    px = project(pts, frame.camera.K(), true)
    got = rays_to_plane(px, frame.camera.K(), T, 0.0)[:, :2]
    return float(np.sqrt(np.mean(np.sum((got - pts[:, :2]) ** 2, axis=1)))) / INCH


@pytest.fixture(scope="module")
def hidden_markers(design):
    """Frames with every marker covered and camera.json wrong, over assorted build states."""
    ids = design.ids()
    cases = [(31, ids, "nominal"), (32, [], "nominal"), (33, ids[:6], "bumped"),
             (34, ids, "bumped"), (35, ids[::2], "nominal"), (38, ids[3:], "bumped")]
    return [site_frame(design, seed, inst, src, ALL_COVERED) for seed, inst, src in cases]


def test_a_wrong_pose_without_markers_is_refused_or_flagged_every_time(design, workcell,
                                                                       hidden_markers):
    solver = PoseSolver(workcell, design=design)
    wrong = 0
    for frame in hidden_markers:
        if table_error_in(frame.camera.T(), frame) < 0.5:
            continue  # a stale pose this close is not wrong
        wrong += 1
        try:
            decision = solver.solve(frame, "camera.json")
        except PoseRefusedError as exc:
            assert "pose refused" in str(exc) and "camera.json" in str(exc)
            continue
        assert not decision.reliable, decision.reason
    assert wrong >= 5


def test_the_true_pose_without_markers_fits_the_table_and_member_tops_but_stays_flagged(
        design, workcell):
    frame = site_frame(design, 41, design.ids(), "true", ALL_COVERED)
    decision = PoseSolver(workcell, design=design).solve(frame)
    assert decision.source == "camera.json" and not decision.reliable
    assert decision.check is not None and decision.check.verdict == "ok", decision.reason


def test_a_cached_calibration_survives_a_person_over_the_markers_and_a_bump_recalibrates(
        design, workcell):
    cache = CalibrationCache()
    solver = PoseSolver(workcell, cache=cache, design=design)
    first = site_frame(design, 51, design.ids())
    d1 = solver.solve(first)
    assert d1.source == "markers" and table_error_in(d1.T, first) < 0.25
    covered = [MarkerCover(marker_id=i, share=1.0) for i in (0, 1, 2, 5)]
    later = site_frame(design, 51, design.ids()[:10], covers=covered)
    d2 = solver.solve(later)
    assert d2.source == "cached" and d2.reliable
    scene = random_scene(51, "indoor")
    cam = scene.camera.model_copy(update={"yaw_deg": scene.camera.yaw_deg + 1.0,
                                          "offset": (scene.camera.offset[0] + 0.03, 0.0)})
    bumped = render_frame(design, design.ids(), scene.model_copy(update={
        "camera": cam, "reported_pose": "nominal", "placement": PlacementSpec(crew=True)}))
    d3 = solver.solve(bumped)
    assert d3.source == "markers" and table_error_in(d3.T, bumped) < 0.25
    assert np.abs(d3.T - d1.T).max() > 0.01


def test_state_command_calibrates_a_nominal_pose_frame_and_refuses_one_without_markers(
        design, tmp_path, capsys, hidden_markers):
    comps = tmp_path / "components.json"
    save_design(design, comps)
    frame = site_frame(design, 61, design.ids())
    write_frame_dir(frame, tmp_path / "f")
    cache = tmp_path / "cache"
    assert main(["state", "--design", str(comps), "--frame", str(tmp_path / "f"), "--out",
                 str(tmp_path / "o"), "--calibration-cache", str(cache)]) == 0
    state = json.loads((tmp_path / "o" / "state.json").read_text())
    assert state["pose"]["source"] == "markers" and state["unreliable"] is False
    assert list(cache.glob("*.json"))  # kept for the next frame of this camera
    capsys.readouterr()
    write_frame_dir(hidden_markers[0], tmp_path / "h")
    assert main(["state", "--design", str(comps), "--frame", str(tmp_path / "h"), "--out",
                 str(tmp_path / "o2"), "--calibration-cache", "none"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "camera.json: pose refused" in err
    assert not (tmp_path / "o2" / "state.json").exists()
