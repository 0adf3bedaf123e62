import numpy as np

from appliance.perception.image import render_perception_image
from appliance.perception.pipeline import perceive
from appliance.perception.refinement import intersection, polygon_area
from appliance.perception.scoring import score_frame
from appliance.perception.settings import PerceptionSettings
from appliance.perception.tracking import Tracker
from tests.perception.conftest import MISSING


def _recall(design, perception, installed):
    found = 0
    for c in design.components:
        if c.component_id not in installed or c.component_id == "window_1_header_layer_1":
            continue
        poly = np.array(c.geometry.corners)
        for r in perception.rectangles:
            rc = np.array(r.corners)
            inter, _ = intersection(rc, poly)
            if inter >= 0.6 * polygon_area(rc) and inter >= 0.5 * polygon_area(poly):
                found += 1
                break
    return found / (len(installed) - 1)


def test_evidence_separates_installed_from_missing_members(design, frame, installed):
    p = perceive(frame, design, profile="indoor")
    ev = {e.component_id: e for e in p.evidence}
    for cid in installed - {"window_1_header_layer_1"}:
        assert ev[cid].at_top > 0.8, cid
    for cid in MISSING - {"window_1_header_layer_2"}:
        assert ev[cid].at_table > 0.8 and ev[cid].at_top < 0.1, cid
    assert ev["window_1_header_layer_1"].at_top > 0.8  # its own top, 1.5 in
    assert ev["window_1_header_layer_2"].at_top < 0.2  # 3.0 in is not there


def test_rectangles_recall_installed_members_in_design_inches(design, frame, installed):
    p = perceive(frame, design, profile="indoor")
    assert _recall(design, p, installed) >= 0.9
    assert all(r.height_in is None or r.height_in > 1.0 for r in p.rectangles)
    assert [r.id for r in p.rectangles] == [f"P{i}" for i in range(len(p.rectangles))]


def test_person_over_members_reads_as_occluded_not_absent(design, occluded_frame):
    p = perceive(occluded_frame, design, profile="indoor")
    ev = {e.component_id: e for e in p.evidence}
    # The box hangs 1 m up over x 180-200 in; by parallax it hides stud_8 (x 215 in).
    assert ev["stud_8"].occluded > 0.2 and ev["stud_8"].at_table < 0.05


def test_paper_pipeline_finds_the_members_and_agrees_with_the_fast_one(design, frame, installed):
    fast = perceive(frame, design, profile="indoor")
    paper = perceive(frame, design, PerceptionSettings(fast=False), profile="indoor")
    truth = {"installed": sorted(installed), "visible": {"window_1_header_layer_1": 0.0}}
    score, details = score_frame(design, paper, truth)  # braces, plates, the trimmer pairs
    assert score.recall >= 0.95 and score.precision >= 0.9, details
    assert abs(len(fast.rectangles) - len(paper.rectangles)) <= 3
    a = {e.component_id: e.at_top for e in fast.evidence}
    b = {e.component_id: e.at_top for e in paper.evidence}
    assert max(abs(a[k] - b[k]) for k in a) < 0.05


def test_ids_are_stable_over_frames_with_a_tracker(design, frame):
    tr = Tracker()
    first = perceive(frame, design, tracker=tr, profile="indoor")
    second = perceive(frame, design, tracker=tr, profile="indoor")
    key = {r.id: tuple(np.round(r.center)) for r in first.rectangles}
    again = {r.id: tuple(np.round(r.center)) for r in second.rectangles}
    assert key == again


def test_perception_image_is_in_the_design_image_frame(design, frame):
    from appliance.perception.image import image_transform

    p = perceive(frame, design, profile="indoor")
    img = render_perception_image(design, p)
    tf = image_transform(design)
    assert img.shape == (tf.height, tf.width, 3) and img.dtype == np.uint8
    assert (img < 250).any()
