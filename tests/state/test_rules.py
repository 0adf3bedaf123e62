"""The rule set is read from the SCM's own keys (dk, layer, opening), not from member types."""

from __future__ import annotations

from appliance.design.model import Design
from appliance.state.rules import build_rules
from tests.fixtures.reference_frame import provisional_design
from tests.state.synthetic import with_openings


def _with_dk() -> Design:
    data = with_openings(provisional_design()).model_dump(mode="json")
    for comp in data["components"]:
        if comp["component_id"] == "window_1_sill_plate":
            comp["dk"] = [{"rule": "carried_by", "requires": ["window_1_cripple_down_1"],
                           "relation": "support"},
                          {"rule": "sill_between_trimmers", "requires": ["window_1_trimmer_left_2"],
                           "relation": "attachment"}]
    return Design.model_validate(data)


def test_dk_entries_replace_the_plain_prerequisite_list():
    rules = build_rules(_with_dk())
    assert rules.prerequisites["window_1_sill_plate"] == {"window_1_cripple_down_1",
                                                          "window_1_trimmer_left_2"}
    relations = {r.relation for r in rules.requirements["window_1_sill_plate"]}
    assert relations == {"support", "attachment"}
    assert "window_1_sill_plate" in rules.dependents["window_1_trimmer_left_2"]


def test_without_dk_topology_prerequisites_are_support_rules():
    rules = build_rules(with_openings(provisional_design()))
    assert rules.prerequisites["stud_1"] == {"bottom_plate"}
    assert rules.requirements["stud_1"][0].relation == "support"


def test_multi_layer_groups_come_from_layer_keys_of_layered_types_only():
    rules = build_rules(with_openings(provisional_design()))
    assert rules.layer_groups == {
        "top_plate": ("top_plate_layer_1", "top_plate_layer_2"),
        "window_1_header": ("window_1_header_layer_1", "window_1_header_layer_2"),
    }


def test_openings_come_from_the_opening_key():
    rules = build_rules(with_openings(provisional_design()))
    assert set(rules.openings) == {"window_1"}
    assert "window_1_king_stud_left" in rules.openings["window_1"]
    assert rules.opening_of["stud_1"] is None
    plain = build_rules(provisional_design())  # no opening keys: no opening rules
    assert plain.openings == {}
