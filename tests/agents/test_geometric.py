"""The geometric Match and Filter agents on inputs built in code."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.agents.base import AgentInputs, validate_filter, validate_match
from appliance.agents.geometric import GeometricBackend
from appliance.perception.model import Perception
from tests.fixtures.reference_frame import KINGS, STUDS, provisional_design
from tests.state.synthetic import (
    box,
    rect_from_corners,
    scene_frame,
    synthetic_perception,
    with_openings,
)


@pytest.fixture(scope="module")
def design():
    return with_openings(provisional_design())


def _inputs(design, perception, frame=None, mode="design_aligned"):
    return AgentInputs(design=design, perception=perception, frame=frame, mode=mode)


def _status(reply):
    return {m.component_id: m for m in reply.component_matches}


def test_every_installed_member_matched_with_high_confidence(design):
    rng = np.random.default_rng(1)
    installed = set(design.ids())
    p = synthetic_perception(design, installed, rng)
    reply = validate_match(GeometricBackend().match(_inputs(design, p)), _inputs(design, p))
    by = _status(reply)
    assert by["window_1_header_layer_2"].match_status == "matched_with_high_confidence"
    assert by["window_1_header_layer_1"].match_status == "unclear"  # hidden under layer 2
    for cid in set(design.ids()) - {"window_1_header_layer_1"}:
        assert by[cid].match_status == "matched_with_high_confidence", cid
        assert by[cid].matched_to is not None
    rect_ids = [by[c].matched_to for c in design.ids() if by[c].matched_to]
    assert len(rect_ids) == len(set(rect_ids)), "one rectangle per member slot"


def test_design_rectangle_id_is_the_index_in_the_design(design):
    p = synthetic_perception(design, set(), np.random.default_rng(0))
    reply = GeometricBackend().match(_inputs(design, p))
    for index, m in enumerate(reply.component_matches):
        assert m.design_rectangle_id == f"rect_{index:03d}"
        assert m.component_id == design.components[index].component_id


def test_empty_table_matches_nothing(design):
    p = synthetic_perception(design, set(), np.random.default_rng(2))
    reply = GeometricBackend().match(_inputs(design, p))
    assert all(m.match_status == "not_matched" for m in reply.component_matches)


def test_rectangles_alone_decide_without_depth_evidence(design):
    rng = np.random.default_rng(3)
    installed = {"bottom_plate", "stud_1", "stud_2", "window_1_king_stud_left"}
    p = synthetic_perception(design, installed, rng, evidence=False)
    reply = GeometricBackend().match(_inputs(design, p))
    seen = {m.component_id for m in reply.component_matches if m.matched_to}
    assert seen == installed


def test_occluded_member_is_unclear_not_uninstalled(design):
    rng = np.random.default_rng(4)
    installed = {"bottom_plate", "stud_3"}
    p = synthetic_perception(design, installed, rng, occluded={"stud_3": 0.95})
    by = _status(GeometricBackend().match(_inputs(design, p)))
    assert by["stud_3"].match_status == "unclear"
    assert by["stud_4"].match_status == "not_matched"


def test_filter_rejects_rectangles_off_the_frame_and_of_wrong_size(design):
    rng = np.random.default_rng(5)
    installed = {"bottom_plate", "stud_1"}
    spurious = [box(260, 20, 300, 21.5), box(30, 40, 50, 60)]  # beside the table; a square
    p = synthetic_perception(design, installed, rng, spurious=spurious)
    frame = scene_frame(design, installed)
    backend = GeometricBackend()
    reply = validate_filter(backend.filter(_inputs(design, p, frame)), _inputs(design, p, frame))
    kept = {r.id for r in p.rectangles if r.id in reply.filtered_rectangles}
    assert len(kept) == 2
    reasons = " | ".join(backend.last_rejections.values())
    assert "off the frame" in reasons and "no member is" in reasons


def test_filter_rejects_leaning_board_and_stacked_lumber(design):
    installed = {"bottom_plate", "stud_2", "stud_3"}
    leaning = box(71.25, 10.0, 72.75, 80.0)  # leaning over stud_4's empty place
    stacked = box(47.25, 40.0, 48.75, 60.0)  # an offcut lying on top of stud_3
    frame = scene_frame(design, installed, leaning=[(leaning, 2.0, 40.0), (stacked, 11.0, 11.0)])
    p = synthetic_perception(design, installed, np.random.default_rng(6))
    rects = list(p.rectangles) + [rect_from_corners(f"P{len(p.rectangles)}", leaning, None),
                                  rect_from_corners(f"P{len(p.rectangles) + 1}", stacked, None)]
    p = Perception(design=p.design, profile=p.profile, rectangles=rects, evidence=p.evidence)
    backend = GeometricBackend()
    reply = backend.filter(_inputs(design, p, frame))
    assert set(reply.filtered_rectangles) == {r.id for r in rects[:-2]}
    why = backend.last_rejections
    assert "leaning" in why[rects[-2].id]
    assert "stacked" in why[rects[-1].id]


def test_filter_keeps_every_true_member_of_a_full_frame(design):
    installed = set(design.ids())
    frame = scene_frame(design, installed)
    p = synthetic_perception(design, installed, np.random.default_rng(7))
    reply = GeometricBackend().filter(_inputs(design, p, frame))
    assert set(reply.filtered_rectangles) == {r.id for r in p.rectangles}


def test_merged_king_stud_and_trimmers_are_uncertain_merges(design):
    installed = {"bottom_plate", "window_1_king_stud_left", "window_1_trimmer_left_1",
                 "window_1_trimmer_left_2"}
    p = synthetic_perception(design, {"bottom_plate"}, np.random.default_rng(8))
    merged = rect_from_corners(f"P{len(p.rectangles)}", box(100, 1.5, 104.5, 94.125))
    full = synthetic_perception(design, installed, np.random.default_rng(8))
    p = Perception(design=p.design, profile="indoor", rectangles=[*p.rectangles, merged],
                   evidence=full.evidence)
    by = _status(GeometricBackend().match(_inputs(design, p)))
    statuses = {by[c].match_status for c in installed - {"bottom_plate"}}
    assert statuses <= {"matched_with_high_confidence", "uncertain_merge", "partial_match"}
    assert "uncertain_merge" in statuses


def test_base_mode_uses_only_the_raw_frame(design):
    installed = set(STUDS) | set(KINGS)
    frame = scene_frame(design, installed)
    lumber = np.array([200, 170, 120], dtype=np.uint8)  # pale yellow-brown
    for c in design.components:
        if c.component_id in installed:
            from appliance.agents.geometric.geometry import project
            px = np.round(project(frame.camera, np.asarray(c.geometry.corners), 5.5))
            import cv2
            cv2.fillPoly(frame.color, [px.astype(np.int32)], lumber.tolist())
    p = synthetic_perception(design, set(design.ids()), np.random.default_rng(9))
    reply = GeometricBackend().match(_inputs(design, p, frame, mode="base"))
    seen = {m.component_id for m in reply.component_matches if m.match_status != "not_matched"}
    assert seen == installed  # the (all-installed) perception was ignored


def test_width_profile_tells_an_empty_slot_from_a_board():
    from appliance.agents.geometric.evidence import WidthProfile

    board_with_bad_edge = WidthProfile((-0.1, 0.2, 3.6, 5.2, 5.4, 5.3, 5.1), 5.5, True)
    slot_seen_through = WidthProfile((5.5, 5.6, 5.4, 4.5, 3.2, 2.6, 1.4), 5.5, True)
    empty_table = WidthProfile((0.1,) * 7, 5.5, True)
    lower_layer_under_it = WidthProfile((3.0,) * 7, 1.5, True)
    assert not board_with_bad_edge.sunken()
    assert slot_seen_through.sunken()
    assert empty_table.sunken()
    assert not lower_layer_under_it.sunken()  # higher than its top: covered, not empty


def test_a_steady_ramp_across_the_width_is_an_empty_slot_but_one_dropped_edge_is_not():
    from appliance.agents.geometric.evidence import WidthProfile

    # Empty 1.5 in slot between installed boards: only two positions more than 1 in low.
    side_face_through_slot = WidthProfile((5.52, 5.44, 5.38, 4.87, 4.73, 4.44, 3.88), 5.5, True)
    board_with_one_bad_edge = WidthProfile((5.18, 5.28, 5.07, 4.98, 4.82, 4.91, -0.07), 5.5, True)
    noisy_board = WidthProfile((5.59, 5.6, 5.23, 4.99, 5.08, 5.35, 3.71), 5.5, True)
    assert side_face_through_slot.sunken()
    assert not board_with_one_bad_edge.sunken()
    assert not noisy_board.sunken()


def test_empty_slot_between_installed_boards_is_not_matched(design):
    installed = {"bottom_plate", "window_1_king_stud_right", "window_1_trimmer_right_2"}
    frame = scene_frame(design, installed)
    # perception fooled by the gap: depth shares and a rectangle say "installed"
    p = synthetic_perception(design, installed | {"window_1_trimmer_right_1"},
                             np.random.default_rng(10))
    by = _status(GeometricBackend().match(_inputs(design, p, frame)))
    assert by["window_1_trimmer_right_1"].match_status == "not_matched"
    assert "width" in by["window_1_trimmer_right_1"].reason
    assert by["window_1_trimmer_right_2"].match_status == "matched_with_high_confidence"


def _blind(design, installed, table_lumber: float):
    """Evidence where stud_1 lies in the depth-blind band; the table's colour as given."""
    p = synthetic_perception(design, installed, np.random.default_rng(11))
    evs = []
    for e in p.evidence:
        if e.component_id == "stud_1":
            e = e.model_copy(update={"at_top": 0.0, "at_table": 0.0, "no_depth": 1.0,
                                     "lumber_color": 0.95})
        elif e.component_id not in installed:
            e = e.model_copy(update={"at_table": 1.0 - e.at_top, "lumber_color": table_lumber})
        evs.append(e)
    rects = [r for r in p.rectangles if r.center[0] > 3.0]  # no rectangle without depth
    return p.model_copy(update={"evidence": evs, "rectangles": rects})


def test_depth_blind_member_is_decided_by_colour_only_off_a_lumber_coloured_table(design):
    installed = {"bottom_plate", "stud_1", "stud_2"}
    on_tarp = _blind(design, installed, table_lumber=0.02)
    by = _status(GeometricBackend().match(_inputs(design, on_tarp)))
    assert by["stud_1"].match_status == "partial_match" and "depth blind" in by["stud_1"].reason
    on_plywood = _blind(design, installed, table_lumber=0.9)
    by = _status(GeometricBackend().match(_inputs(design, on_plywood)))
    assert by["stud_1"].match_status == "unclear"


def test_small_member_is_judged_by_raw_core_samples_not_pixel_shares():
    from appliance.agents.geometric.evidence import small_member_evidence
    from appliance.design.model import Design
    from appliance.perception.model import ComponentEvidence

    data = with_openings(provisional_design()).model_dump(mode="json")
    tiny = next(c for c in data["components"] if c["component_id"] == "window_1_cripple_up_1")
    tiny["geometry"].update(bounding_box=[119.25, 93.25, 120.75, 94.125], length=1.5,
                            width=0.875, orientation_deg=0.0, center=[120.0, 93.6875],
                            corners=[[119.25, 93.25], [120.75, 93.25], [120.75, 94.125],
                                     [119.25, 94.125]])
    design = Design.model_validate(data)
    noisy = [ComponentEvidence(component_id="window_1_cripple_up_1", pixels=15, at_top=0.3)]
    there = small_member_evidence(scene_frame(design, {"window_1_cripple_up_1"}), design, noisy)
    gone = small_member_evidence(scene_frame(design, set()), design, noisy)
    assert there[0].at_top == 1.0 and gone[0].at_top == 0.0
