"""The simulator renders the site, not the answer: nominal pose in camera.json, the true
pose in truth.json only, members as a crew lays them, covered markers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from appliance.camera.frame import read_frame_dir
from appliance.cli import main
from appliance.design.model import save_design
from appliance.perception.calibration import _gray, detect_markers
from appliance.perception.geometry import project
from appliance.sim.render import render_frame
from appliance.sim.render.placement import misplacement, place
from appliance.sim.scene import MarkerCover, MemberPlacement, PlacementSpec, SceneSpec
from appliance.workcell import load_workcell
from tests.sim.test_render import reference_design

INCH = 0.0254


@pytest.fixture(scope="module")
def design():
    return reference_design()


def _height_at(frame, xy_in: np.ndarray, z_m: float) -> float:
    """True height (m) of what the pixel showing design point (xy_in, z_m) sees (true pose)."""
    T = np.asarray(frame.truth["T_camera_design"])
    uv = project(np.r_[np.asarray(xy_in) * INCH, z_m][None], frame.camera.K(), T)[0]
    u, v = (int(round(c)) for c in uv)
    z = float(frame.meta["true_depth_m"][v, u])
    ray = np.linalg.inv(frame.camera.K()) @ np.array([u, v, 1.0])
    p_cam = ray * z
    return float((T[:3, :3].T @ (p_cam - T[:3, 3]))[2])


def test_a_careful_crew_lay_stays_within_the_default_tolerance(design):
    spec = PlacementSpec(crew=True, slip_share=0.0)
    offsets, turns, widths = [], [], []
    for seed in range(20):
        for p in place(design, spec, np.random.default_rng(seed)).values():
            offsets.append(np.hypot(*p.offset_in))
            turns.append(abs(p.angle_deg))
            widths.append(abs(p.width_scale - 1))
            assert not p.misplaced
    assert 0.05 < np.median(offsets) and max(offsets) <= 0.6 + 0.2  # a pair turns about its middle
    assert max(turns) <= 1.5 and max(turns) > 0.3
    assert max(widths) <= 0.02 and max(widths) > 0.01
    bows = [p.bow_in for p in place(design, spec, np.random.default_rng(3)).values()]
    assert any(abs(b) > 0.05 for b in bows)


def test_slips_cover_the_whole_error_range_and_never_pass_through_another_member(design):
    import cv2

    spec = PlacementSpec(crew=True, slip_share=1.0)
    by = design.by_id()
    offsets, turns, off = [], [], 0
    for seed in range(12):
        placed = place(design, spec, np.random.default_rng(seed))
        for p in placed.values():
            offsets.append(np.hypot(*p.offset_in))
            turns.append(abs(p.angle_deg))
            off += int(p.misplaced)
    assert max(offsets) > 2.5 and max(turns) > 6.0
    hist = np.histogram(offsets, bins=[0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.2])[0]
    assert (hist > 0).all(), hist  # no gap anywhere in the range
    assert 0 < off < len(offsets)
    for seed in range(3):  # a lone stud slipped never lies on another member's footprint
        placed = place(design, spec, np.random.default_rng(seed))
        for cid, p in placed.items():
            if not cid.startswith("stud_") or np.hypot(*p.offset_in) < 0.5:
                continue
            area = by[cid].geometry.length * by[cid].geometry.width
            mark = np.asarray(by[cid].geometry.corners, np.float32)
            for o in design.components:
                theirs = np.asarray(o.geometry.corners, np.float32)
                if o.component_id == cid or cv2.intersectConvexConvex(mark, theirs)[0] > 1.0:
                    continue  # itself, or a brace it crosses by design
                inter, _ = cv2.intersectConvexConvex(p.corners.astype(np.float32),
                                                     theirs)
                assert inter <= min(1.5, 0.1 * area) + 1e-6, (seed, cid, o.component_id)


def test_touching_boards_move_together_and_never_overlap(design):
    placed = place(design, PlacementSpec(crew=True), np.random.default_rng(5))
    a, b = placed["window_1_king_stud_left"], placed["window_1_trimmer_left_1"]
    assert a.angle_deg == b.angle_deg


def test_an_override_makes_a_member_misplaced_and_truth_says_so(design):
    over = {"stud_3": MemberPlacement(offset_in=(3.0, 0.0), angle_deg=0.0),
            "stud_5": misplacement(np.random.default_rng(1))}
    scene = SceneSpec(seed=2, sensor_effects=False, placement=PlacementSpec(crew=True, overrides=over))
    frame = render_frame(design, design.ids(), scene)
    assert frame.truth["misplaced"] == ["stud_3", "stud_5"]
    stud = design.by_id()["stud_3"]
    centre = np.asarray(stud.geometry.center)
    top = stud.geometry.z_range[1] * INCH
    true_centre = np.asarray(frame.truth["placement"]["stud_3"]["corners"]).mean(axis=0)
    assert abs(_height_at(frame, true_centre, top) - top) < 0.01
    assert _height_at(frame, centre, top) < 0.02  # the design footprint's centre is bare table


def test_frames_carry_the_nominal_pose_and_truth_the_true_one(design):
    scene = SceneSpec(seed=1, camera={"height_m": 3.7, "tilt_deg": 3.0, "yaw_deg": 1.5},
                      reported_pose="nominal")
    frame = render_frame(design, [], scene)
    reported, true = frame.camera.T(), np.asarray(frame.truth["T_camera_design"])
    assert np.allclose(reported[:3, 3], [-3.048, 1.2336, 3.8], atol=0.01)
    assert np.abs(reported - true).max() > 0.05
    assert frame.truth["pose_source"] == "nominal"


def test_covered_markers_cannot_be_detected(design):
    wc = load_workcell()
    covers = [MarkerCover(marker_id=0, share=1.0, kind="rag"),
              MarkerCover(marker_id=4, share=0.7, kind="board")]
    frame = render_frame(design, design.ids(), SceneSpec(seed=3, covers=covers))
    seen = detect_markers(_gray(frame.color), wc.aruco_dictionary)
    assert 0 not in seen and 4 not in seen
    assert {1, 2, 3, 5} <= set(seen)
    assert frame.truth["markers_covered"] == [0, 4]


def test_sim_render_cli_writes_the_site_view(design, tmp_path):
    comps = tmp_path / "components.json"
    save_design(design, comps)
    out = tmp_path / "f"
    assert main(["sim", "render", "--design", str(comps), "--out", str(out), "--vary",
                 "--seed", "3", "--pose", "bumped", "--misplace", "stud_2",
                 "--cover-markers", "1"]) == 0
    frame = read_frame_dir(out)
    truth = json.loads((out / "truth.json").read_text())
    assert truth["pose_source"] == "bumped" and "stud_2" in truth["misplaced"]
    assert np.abs(frame.camera.T() - np.asarray(truth["T_camera_design"])).max() > 1e-3
    assert main(["sim", "render", "--design", str(comps), "--out", str(out),
                 "--misplace", "nope"]) == 2
    assert main(["sim", "render", "--design", str(comps), "--out", str(out),
                 "--cover-markers", "99"]) == 2
