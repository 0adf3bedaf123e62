"""Drawings in other styles import to the same frame: units, origin, blocks, entity kinds."""

from __future__ import annotations

import pytest

from appliance.design.authoring import DrawingStyle
from appliance.design.importer import import_design
from appliance.design.walls import reference_wall
from tests.design.helpers import draw, max_corner_error
from tests.fixtures.reference_frame import PREREQUISITES

ALL_LINES = {k: "lines" for k in ("plate", "stud", "opening", "header", "brace")}
ALL_BLOCKS = {k: "block" for k in ("plate", "stud", "opening", "header", "brace")}
ALL_POLY = {k: "polyline" for k in ("plate", "stud", "opening", "header", "brace")}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = draw(tmp_path_factory.mktemp("ref"), reference_wall())
    return import_design(path)


def _same_frame(design, reference) -> None:
    assert sorted(design.ids()) == sorted(reference.ids())
    assert max_corner_error(design, reference) <= 0.01
    by_id = design.by_id()
    for ref in reference.components:
        c = by_id[ref.component_id]
        assert c.type == ref.type
        assert set(c.topology.prerequisites) == PREREQUISITES[c.component_id]
        assert abs(c.physical.mass_kg - ref.physical.mass_kg) <= 0.01


@pytest.mark.parametrize("units,origin", [("mm", (5000.0, -3000.0)), ("cm", (-120.0, 40.0)),
                                          ("foot", (10.0, 10.0)), ("m", (2.0, 3.0))])
def test_metric_and_imperial_units_at_an_offset_origin_import_identically(tmp_path, reference, units, origin):
    style = DrawingStyle(units=units, origin=origin)
    design = import_design(draw(tmp_path, reference_wall(), style))
    _same_frame(design, reference)
    assert "INSUNITS" in design.construction_constants["units_decision"]


def test_missing_insunits_recovers_scale_from_lumber_thickness(tmp_path, reference):
    style = DrawingStyle(units="mm", insunits=None, origin=(300.0, 300.0))
    design = import_design(draw(tmp_path, reference_wall(), style))
    _same_frame(design, reference)
    note = design.construction_constants["units_decision"]
    assert "not set" in note and "lumber thickness" in note and "millimetres" in note


def test_contradicting_insunits_is_overruled_by_the_geometry(tmp_path, reference):
    style = DrawingStyle(units="mm", insunits=1)  # header says inches, drawn in millimetres
    design = import_design(draw(tmp_path, reference_wall(), style))
    _same_frame(design, reference)
    assert "contradicts" in design.construction_constants["units_decision"]


@pytest.mark.parametrize("transform", ["plain", "rotated", "mirrored", "scaled"])
def test_members_as_block_inserts_import_identically(tmp_path, reference, transform):
    style = DrawingStyle(kinds=ALL_BLOCKS, block_transform=transform)
    _same_frame(import_design(draw(tmp_path, reference_wall(), style)), reference)


def test_nested_blocks_inside_a_scaled_wall_block_import_identically(tmp_path, reference):
    style = DrawingStyle(units="mm", kinds=ALL_BLOCKS, block_transform="rotated", nest=True,
                         origin=(1000.0, 2000.0))
    _same_frame(import_design(draw(tmp_path, reference_wall(), style)), reference)


def test_everything_as_split_lines_imports_identically(tmp_path, reference):
    style = DrawingStyle(kinds=ALL_LINES, split_lines=True)  # header plies: lines on two layers
    _same_frame(import_design(draw(tmp_path, reference_wall(), style)), reference)


def test_old_style_polylines_without_annotation_import_identically(tmp_path, reference):
    style = DrawingStyle(kinds=ALL_POLY, annotate=False)
    _same_frame(import_design(draw(tmp_path, reference_wall(), style)), reference)


def test_studs_as_one_minsert_array_import_as_separate_studs(tmp_path):
    import ezdxf

    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 1
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (96, 0), (96, 1.5), (0, 1.5)], close=True)
    msp.add_lwpolyline([(0, 94.125), (96, 94.125), (96, 95.625), (0, 95.625)], close=True)
    block = doc.blocks.new("STUD")
    block.add_lwpolyline([(0, 0), (1.5, 0), (1.5, 92.625), (0, 92.625)], close=True)
    studs = msp.add_blockref("STUD", (0, 1.5))
    studs.dxf.column_count = 6
    studs.dxf.column_spacing = 16.0
    msp.add_blockref("STUD", (94.5, 1.5))
    doc.saveas(tmp_path / "minsert.dxf")
    design = import_design(tmp_path / "minsert.dxf")
    xs = [design.by_id()[f"stud_{i}"].geometry.bounding_box[0] for i in range(1, 8)]
    assert xs == [0.0, 16.0, 32.0, 48.0, 64.0, 80.0, 94.5]
    assert len(design.components) == 9


def test_single_header_outline_labelled_two_ply_imports_as_two_layers(tmp_path, reference):
    import ezdxf

    path = draw(tmp_path, reference_wall(), DrawingStyle(annotate=False))
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    for e in list(msp.query("LWPOLYLINE[layer=='HEADER_PLY2']")):
        msp.delete_entity(e)
    msp.add_text("(2) 2x10 HEADER", height=1.2).set_placement((130, 65.5))
    doc.saveas(path)
    design = import_design(path)
    assert sorted(design.ids()) == sorted(reference.ids())
    assert design.by_id()["window_1_header_layer_2"].geometry.z_range == [1.5, 3.0]
