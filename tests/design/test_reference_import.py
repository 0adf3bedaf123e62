"""The shipped reference drawing imports to exactly the 27 components of reference-frame.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from appliance.design.importer import import_design
from appliance.design.model import load_design, save_design
from tests.fixtures.reference_frame import BRACE_MASS, BRACE_Z, BRACES, PREREQUISITES, ROWS

REFERENCE = Path(__file__).resolve().parents[2] / "configs" / "designs" / "reference-frame.dxf"


@pytest.fixture(scope="module")
def design():
    return import_design(REFERENCE)


def test_reference_has_exactly_the_27_component_ids(design):
    assert sorted(design.ids()) == sorted([r[0] for r in ROWS] + list(BRACES))


def test_reference_types_footprints_z_masses_and_layers_match_the_table(design):
    by_id = design.by_id()
    for cid, ctype, x0, y0, x1, y1, z0, z1, mass, group in ROWS:
        c = by_id[cid]
        assert c.type == ctype, cid
        assert np.allclose(c.geometry.bounding_box, [x0, y0, x1, y1], atol=0.01), cid
        assert np.allclose(c.geometry.z_range, [z0, z1], atol=0.01), cid
        assert abs(c.physical.mass_kg - mass) <= 0.01, (cid, c.physical.mass_kg)
        assert c.layer.group_id == group, cid


def test_reference_braces_are_the_parallelograms_of_the_table(design):
    by_id = design.by_id()
    for cid, corners in BRACES.items():
        c = by_id[cid]
        assert c.type == "diagonal_brace"
        got = sorted(map(tuple, c.geometry.corners))
        assert np.allclose(got, sorted(corners), atol=0.01), cid
        assert np.allclose(c.geometry.z_range, BRACE_Z, atol=0.01)
        assert abs(c.physical.mass_kg - BRACE_MASS) <= 0.01


def test_reference_prerequisites_follow_the_assembly_rules(design):
    for c in design.components:
        assert set(c.topology.prerequisites) == PREREQUISITES[c.component_id], c.component_id


def test_prerequisites_are_the_union_of_the_dk_rules(design):
    for c in design.components:
        dk = c.model_extra["dk"]
        assert all(r["relation"] in {"support", "attachment", "layer"} for r in dk)
        assert sorted({x for r in dk for x in r["requires"]}) == c.topology.prerequisites


def test_layer_indices_follow_the_naming_semantics(design):
    by_id = design.by_id()
    assert by_id["window_1_trimmer_left_1"].layer.index == 1  # outer, against the king stud
    assert by_id["window_1_trimmer_left_2"].layer.index == 2
    assert by_id["window_1_header_layer_2"].layer.index == 2
    assert by_id["top_plate_layer_1"].geometry.bounding_box[1] < by_id["top_plate_layer_2"].geometry.bounding_box[1]


def test_openings_and_connections_are_recorded(design):
    by_id = design.by_id()
    assert by_id["window_1_sill_plate"].model_extra["opening"] == "window_1"
    assert by_id["stud_1"].model_extra["opening"] is None
    assert "window_1_trimmer_left_1" in by_id["window_1_king_stud_left"].topology.connected_to
    assert "stud_2" in by_id["diagonal_brace_left"].topology.connected_to
    assert "window_1_header_layer_1" in by_id["window_1_header_layer_2"].topology.connected_to


def test_units_decision_is_recorded(design):
    assert "INSUNITS=1" in design.construction_constants["units_decision"]
    assert design.construction_constants["density_kg_m3"] == 450.0
    assert design.frame_id == "Gable Wall Framing - Frame 1"


def test_components_json_round_trips_through_load_design(design, tmp_path):
    save_design(design, tmp_path / "components.json")
    again = load_design(tmp_path / "components.json")
    assert again.ids() == design.ids()
    assert again.model_dump() == design.model_dump()
