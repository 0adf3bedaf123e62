"""Members as a crew places them: found near their footprints, misplaced ones reported."""

from __future__ import annotations

import math

import pytest

from appliance.agents.base import AgentChain
from appliance.agents.geometric import GeometricBackend
from appliance.perception.pipeline import perceive
from appliance.sim.render.frame import render_frame
from appliance.sim.scene import MemberPlacement, PlacementSpec, random_scene
from appliance.state.synthesis import synthesize

MOVED = {"stud_3": MemberPlacement(offset_in=(3.0, 0.0)),
         "stud_7": MemberPlacement(angle_deg=7.0),
         "window_1_cripple_up_1": MemberPlacement(offset_in=(-2.5, 0.4), angle_deg=-6.0)}


@pytest.fixture(scope="module")
def placed(design):
    scene = random_scene(31, "indoor").model_copy(update={
        "placement": PlacementSpec(crew=True, overrides=MOVED)})
    frame = render_frame(design, set(design.ids()), scene)
    p = perceive(frame, design)
    state = synthesize(design, frame, p, AgentChain([GeometricBackend()]))
    return frame, p, state


def test_misplaced_members_are_reported_misplaced_and_not_installed(placed):
    frame, p, state = placed
    by = {c.component_id: c for c in state.components}
    for cid in MOVED:
        assert by[cid].match_status == "misplaced", (cid, by[cid].reason)
        assert by[cid].status == "uninstalled"
        assert by[cid].model_extra["placement"] == "misplaced"
    ev = {e.component_id: e.model_extra for e in p.evidence}
    assert abs(ev["stud_3"]["offset_in"][0] - 3.0) <= 0.5
    assert abs(abs(ev["stud_7"]["angle_deg"]) - 7.0) <= 1.0
    assert not [a for a in state.audit if a.component_id in MOVED and a.action == "added"]


def test_correctly_placed_members_are_found_where_they_lie(placed):
    frame, p, state = placed
    truth = frame.truth["placement"]
    ev = {e.component_id: e.model_extra for e in p.evidence}
    errors = []
    for c in state.components:
        if c.component_id in MOVED or frame.truth["visible"].get(c.component_id, 0) < 0.5:
            continue
        assert c.status == "installed", (c.component_id, c.reason)
        assert c.match_status != "misplaced"
        e = ev[c.component_id]
        if e["placement"] == "on_footprint":
            tx, ty = truth[c.component_id]["offset_in"]
            errors.append(math.hypot(e["offset_in"][0] - tx, e["offset_in"][1] - ty))
    assert len(errors) >= 15
    assert sorted(errors)[len(errors) // 2] <= 0.4  # median centre error of the fit, inches


def test_an_empty_slot_is_not_found_on_its_neighbour(design):
    scene = random_scene(32, "indoor").model_copy(update={"placement": PlacementSpec(crew=True)})
    installed = set(design.ids()) - {"window_1_trimmer_left_2", "window_1_trimmer_right_2"}
    p = perceive(render_frame(design, installed, scene), design)
    ev = {e.component_id: e.model_extra for e in p.evidence}
    for cid in ("window_1_trimmer_left_2", "window_1_trimmer_right_2"):
        assert ev[cid]["placement"] == "not_found", (cid, ev[cid])


#: boards pushed outward at the frame's edges, where the side face turned to the camera
#: widens what is seen at their top level towards the frame (measured short before; the
#: left end stud is not here: past the image's left border the depth has its stereo band)
EDGE = {"stud_9": MemberPlacement(offset_in=(1.8, 0.0)),
        "top_plate_layer_2": MemberPlacement(offset_in=(0.0, 1.8))}


def _overridden(design, seed: int, overrides: dict, absent: frozenset = frozenset()):
    """Perception and state of a frame with these members moved (true pose)."""
    scene = random_scene(seed, "indoor").model_copy(update={
        "placement": PlacementSpec(crew=True, overrides=overrides), "reported_pose": "true"})
    frame = render_frame(design, set(design.ids()) - absent, scene)
    p = perceive(frame, design)
    state = synthesize(design, frame, p, AgentChain([GeometricBackend()]))
    by = {c.component_id: c for c in state.components}
    for cid in overrides:
        assert by[cid].match_status == "misplaced", (cid, by[cid].reason)
    return p, state, by


def test_boards_pushed_outward_at_the_frame_edge_are_misplaced(design):
    _, state, by = _overridden(design, 37, EDGE)
    # top_plate_layer_1 lies on its mark beside the moved layer 2: never given its board
    assert by["top_plate_layer_1"].status == "installed"
    assert by["top_plate_layer_1"].match_status != "misplaced"
    wrong = [c.component_id for c in state.components if c.component_id not in EDGE
             and c.match_status == "misplaced"]
    assert not wrong


#: boards slid mostly along their length at the frame's edges (an end stud past a plate's
#: end, a plate past the frame's end): the sideways part alone is within a crew's tolerance
ALONG = {"stud_9": MemberPlacement(offset_in=(0.7, -2.3)),
         "top_plate_layer_2": MemberPlacement(offset_in=(2.4, 0.6))}


@pytest.mark.xfail(strict=True, reason="known miss at the frame's ends: neither board's "
                   "vacated end is seen empty. It passed before only on a depth shift 2-3 px "
                   "wrong (0, -3 for the true -2, 0); with the true shift the old code missed "
                   "both boards too")
def test_boards_slid_along_their_length_are_misplaced(design):
    p, state, _ = _overridden(design, 41, ALONG)
    ev = {e.component_id: e.model_extra for e in p.evidence}
    for cid, m in ALONG.items():
        got = ev[cid]["offset_in"]
        assert math.hypot(got[0] - m.offset_in[0], got[1] - m.offset_in[1]) <= 1.0, (cid, got)
    wrong = [c.component_id for c in state.components if c.component_id not in ALONG
             and c.match_status == "misplaced"]
    assert not wrong


def test_a_board_between_two_empty_marks_of_alike_members_is_misplaced_for_both(design):
    # the left king stud slid 3 in towards the empty mark of stud_5 (same length and
    # width): the board lies off both marks, nearer stud_5's; whose it is cannot be seen
    moved = {"window_1_king_stud_left": MemberPlacement(offset_in=(-3.0, 0.2))}
    _, state, by = _overridden(design, 43, moved, frozenset({"stud_5"}))
    assert by["stud_5"].match_status == "misplaced", by["stud_5"].reason
    assert by["stud_5"].status == "uninstalled"
    wrong = [c.component_id for c in state.components
             if c.component_id not in ("stud_5", *moved) and c.match_status == "misplaced"]
    assert not wrong


def test_a_board_beside_a_neighbours_turned_lay_is_not_misplaced(design):
    # outdoor, calibrated pose: the right trimmers lie 1.2 deg turned (crew lay), so the
    # inner one's top shows a strip beside its own mark; with the sill slid up, a band of
    # trimmer_right_1's width beside trimmer_right_2 was half full (0.56) and read as
    # trimmer_right_1 lying 2.75 in off. That strip is trimmer_right_2's board as it lies.
    import numpy as np

    from appliance.perception.calibration import calibrate
    from appliance.workcell import load_workcell

    ids = design.ids()
    rng = np.random.default_rng([21011, 11])
    installed = sorted(ids) if rng.random() < 0.5 else sorted(
        rng.choice(ids, size=int(rng.integers(8, len(ids))), replace=False).tolist())
    moved = {"window_1_sill_plate": MemberPlacement(offset_in=(-0.234, 2.452)),
             "window_1_cripple_down_1": MemberPlacement(angle_deg=9.31)}
    scene = random_scene(21011, "outdoor").model_copy(update={
        "reported_pose": "nominal", "placement": PlacementSpec(
            crew=True, max_offset_in=0.5, max_angle_deg=2.0, max_end_shift_in=1.0,
            slip_share=0.0, overrides=moved)})  # the lay this frame was found with
    wc = load_workcell()
    frame = render_frame(design, installed, scene, wc)
    frame.camera.T_camera_design = calibrate(frame, wc).T_camera_design.tolist()
    lay = frame.truth["placement"]["window_1_trimmer_right_2"]
    assert abs(lay["angle_deg"]) > 1.0 and "window_1_king_stud_right" not in installed
    ev = {e.component_id: e.model_extra for e in perceive(frame, design).evidence}
    assert ev["window_1_trimmer_right_1"]["placement"] != "misplaced", ev["window_1_trimmer_right_1"]
    assert {k for k, v in ev.items() if v.get("placement") == "misplaced"} == set(moved)


#: bench_placement frames once read with a correctly placed member misplaced: 35007 (stud_5
#: on its mark, turned 1.2 deg and a quarter hidden, took the misplaced king stud's board
#: beside it) and 39021 (a top plate "slid" along onto the end of a misplaced end stud)
BENCH_FRAMES = [(35007, "cluttered"), (39021, "clean")]


@pytest.mark.parametrize(("seed", "kind"), BENCH_FRAMES)
def test_bench_frames_flag_only_the_misplaced_boards(seed, kind):
    import cv2

    from appliance.design.importer import import_design
    from appliance.workcell import load_workcell
    from tests.bench.bench_placement import MIN_VISIBLE, bench_frame

    cv2.setNumThreads(1)
    reference = import_design("configs/designs/reference-frame.dxf")
    frame = bench_frame(reference, load_workcell(), seed, kind, slips=None)
    assert frame is not None
    state = synthesize(reference, frame, perceive(frame, reference), AgentChain([GeometricBackend()]))
    truth, by = frame.truth, {c.component_id: c for c in state.components}
    bad = set(truth["misplaced"])
    seen = {c for c in truth["installed"] if truth["visible"].get(c, 0.0) >= MIN_VISIBLE}
    assert sorted(c for c in seen - bad if by[c].match_status == "misplaced") == []
    assert sorted(c for c in seen & bad if by[c].match_status != "misplaced") == []
