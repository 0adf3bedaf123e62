"""Doors, several windows, plain walls and gable ends: no member lost or invented, right roles."""

from __future__ import annotations

import pytest

from appliance.design.authoring import DrawingStyle
from appliance.design.importer import import_design
from appliance.design.walls import Brace, Opening, WallSpec
from tests.design.helpers import draw, footprints_match

DOOR = WallSpec(length=144, height=97.125, spacing=16, openings=[Opening(40, 78, 0, 82.0, header_depth=7.25)])
TWO_WINDOWS = WallSpec(length=288, height=97.125, spacing=16, openings=[
    Opening(40.5, 76.5, 36, 72, 7.25), Opening(180.5, 228.5, 30, 70, 9.25, header_plies=3)])
PLAIN = WallSpec(length=96, height=97.125, spacing=16, top_plies=1)
GABLE = WallSpec(length=192, height=97.125, spacing=16, top_plies=1, peak_height=160)


def _import(tmp_path, spec, style=None):
    design = import_design(draw(tmp_path, spec, style))
    assert footprints_match(design, spec)  # nothing lost or invented
    return design


def _types(design) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in design.components:
        out[c.type] = out.get(c.type, 0) + 1
    return out


def test_door_wall_has_an_interrupted_bottom_plate_and_no_sill(tmp_path):
    design = _import(tmp_path, DOOR)
    by_id = design.by_id()
    assert _types(design) == {"bottom_plate": 2, "top_plate": 2, "stud": 7, "king_stud": 2,
                              "trimmer": 4, "header": 2, "cripple": 2}
    assert by_id["bottom_plate_1"].geometry.bounding_box[2] == pytest.approx(40.0)
    assert by_id["bottom_plate_2"].geometry.bounding_box[0] == pytest.approx(78.0)
    assert by_id["door_1_trimmer_right_2"].topology.prerequisites == ["bottom_plate_2", "door_1_trimmer_right_1"]
    assert all(c.model_extra["opening"] == "door_1" for c in design.components if c.component_id.startswith("door_1"))
    assert not any("sill" in cid for cid in design.ids())


def test_two_windows_are_numbered_left_to_right_with_their_own_members(tmp_path):
    design = _import(tmp_path, TWO_WINDOWS)
    by_id = design.by_id()
    assert by_id["window_1_header_layer_1"].geometry.center[0] < by_id["window_2_header_layer_1"].geometry.center[0]
    assert [c for c in design.ids() if c.startswith("window_2_header")] == [
        "window_2_header_layer_1", "window_2_header_layer_2", "window_2_header_layer_3"]
    assert by_id["window_2_header_layer_3"].geometry.z_range == [3.0, 4.5]
    assert by_id["window_2_sill_plate"].topology.prerequisites == [
        "window_2_cripple_down_1", "window_2_cripple_down_2", "window_2_cripple_down_3",
        "window_2_trimmer_left_2", "window_2_trimmer_right_2"]
    studs = [by_id[f"stud_{i}"].geometry.center[0] for i in range(1, 13)]
    assert studs == sorted(studs)


def test_plain_wall_is_plates_and_studs_only(tmp_path):
    design = _import(tmp_path, PLAIN)
    assert _types(design) == {"bottom_plate": 1, "top_plate": 1, "stud": 7}
    assert design.by_id()["top_plate"].layer.group_id is None
    assert design.by_id()["top_plate"].topology.prerequisites == [f"stud_{i}" for i in range(1, 8)]


def test_gable_end_has_raked_top_plates_and_studs_cut_to_the_slope(tmp_path):
    design = _import(tmp_path, GABLE)
    by_id = design.by_id()
    assert _types(design) == {"bottom_plate": 1, "top_plate": 2, "stud": 12}
    left, right = by_id["top_plate_left"], by_id["top_plate_right"]
    assert 30 < left.geometry.orientation_deg < 60 and 120 < right.geometry.orientation_deg < 150
    stud = by_id["stud_2"].geometry.corners
    tops = sorted(y for _, y in stud)[2:]
    assert tops[1] - tops[0] > 0.5  # the top is cut to the slope, not square
    assert "stud_2" in left.topology.prerequisites and "stud_11" in right.topology.prerequisites


def test_gable_end_drawn_as_blocks_in_millimetres_imports_the_same(tmp_path):
    kinds = {k: "block" for k in ("plate", "stud", "opening", "header", "brace")}
    style = DrawingStyle(units="mm", kinds=kinds, block_transform="mirrored", origin=(-500.0, 800.0))
    design = _import(tmp_path, GABLE, style)
    assert "top_plate_left" in design.ids() and len(design.components) == 15


def test_window_wall_with_braces_crossing_a_king_stud_keeps_the_rules_acyclic(tmp_path):
    spec = WallSpec(length=192, height=97.125, spacing=16, openings=[Opening(56.5, 135.5, 27, 60.875)],
                    braces=[Brace(3.0, 60.0)])
    design = _import(tmp_path, spec)
    brace = design.by_id()["diagonal_brace"]
    assert "window_1_king_stud_left" in brace.topology.prerequisites
    assert "bottom_plate" in brace.topology.prerequisites
