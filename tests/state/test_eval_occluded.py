"""`eval pss` scores an occluded verdict as neither right nor wrong, in a column of its own,
and counts the occluded verdicts the truth shows mostly visible; the truth's misplaced
boards are judged by the site's own tolerance."""

from __future__ import annotations

from appliance.perception.settings import PlacementSettings
from appliance.state.evaluate import Cell, judged_truth, truth_installed

IDS = ["a", "b", "c", "d"]


def test_an_occluded_member_is_left_out_of_the_accuracy_and_counted_apart():
    cell = Cell()
    cell.add({"a", "b", "c"}, {"a", "b"}, IDS, "f1", occluded={"c"}, visible={"c": 0.2})
    d = cell.as_dict()
    assert d["accuracy"] == 1.0 and d["false_uninstalled"] == 0
    assert d["occluded"] == 1 and d["occluded_mostly_visible"] == 0
    assert abs(d["occluded_share"] - 0.25) < 1e-9


def test_an_occluded_verdict_on_a_member_in_plain_view_is_counted():
    cell = Cell()
    cell.add({"a", "b"}, {"a"}, IDS, "f1", occluded={"b"}, visible={"b": 0.95})
    cell.add({"a", "b"}, {"a"}, IDS, "f2")  # not occluded: a plain miss
    d = cell.as_dict()
    assert d["occluded_mostly_visible"] == 1 and d["false_uninstalled"] == 1
    assert abs(d["accuracy"] - (1.0 + 0.75) / 2) < 1e-9


def _truth(offset: float, angle: float, half: float) -> dict:
    return {"installed": ["a"], "status": {"a": "installed", "b": "uninstalled"},
            "misplaced": [], "placement": {"a": {"offset_in": [offset, 0.0], "angle_deg": angle,
                                                 "half_length_in": half}}}


def test_truth_is_judged_by_the_sites_tolerance():
    loose, tight = PlacementSettings(), PlacementSettings(misplaced_offset_in=0.5)
    assert truth_installed(judged_truth(_truth(0.8, 0.0, 40), loose)) == {"a"}
    assert truth_installed(judged_truth(_truth(0.8, 0.0, 40), tight)) == set()
    # a short block turned 5 deg moves its ends under the offset tolerance: on its mark
    assert truth_installed(judged_truth(_truth(0.0, 5.0, 7.0), loose)) == {"a"}
    assert truth_installed(judged_truth(_truth(0.0, 5.0, 46.0), loose)) == set()
