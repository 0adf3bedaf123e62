"""Drafting styles from outside: plies as coincident outlines, lumber sizes, rotated and
mirrored walls, each imported exactly against the reference frame's answer key."""

from __future__ import annotations

import ezdxf
import numpy as np
import pytest

from appliance.design.authoring import DrawingStyle
from appliance.design.importer import import_design
from appliance.design.settings import DesignSettings
from appliance.design.walls import reference_wall
from appliance.errors import BadInputError
from tests.design.helpers import draw
from tests.fixtures.reference_frame import BRACES, PREREQUISITES, ROWS

LINES = {k: "lines" for k in ("plate", "stud", "opening", "header", "brace")}
POLYS = {k: "lwpolyline" for k in ("plate", "stud", "opening", "header", "brace")}
QUIET = dict(annotate=False)


def assert_reference(design, depth: float, ply_source: str = "plies") -> None:
    """Ids, types, footprints (0.01 in), z from `depth`, plies and prerequisites exact."""
    by_id = design.by_id()
    assert sorted(by_id) == sorted([r[0] for r in ROWS] + list(BRACES))
    for cid, ctype, x0, y0, x1, y1, z0, z1, _, group in ROWS:
        c = by_id[cid]
        assert c.type == ctype, cid
        assert np.allclose(c.geometry.bounding_box, [x0, y0, x1, y1], atol=0.01), cid
        want = (z0, z1) if ctype == "header" else (0.0, depth)
        assert np.allclose(c.geometry.z_range, want, atol=1e-3), (cid, c.geometry.z_range)
        assert c.layer.group_id == group, cid
        assert set(c.prerequisites) == PREREQUISITES[cid], cid
    for cid, corners in BRACES.items():
        c = by_id[cid]
        assert sorted(map(tuple, np.round(c.geometry.corners, 2))) == sorted(
            map(tuple, np.round(corners, 2)))
        assert np.allclose(c.geometry.z_range, (depth - 0.75, depth), atol=1e-3)
        assert set(c.prerequisites) == PREREQUISITES[cid]
    assert by_id["window_1_header_layer_1"].model_extra["lumber"]["source"] == ply_source


def codes(design) -> list[str]:
    return [e["code"] for e in design.construction_constants["import_audit"]]


STYLES = {
    # name: (drawing style, --lumber, site settings, expected depth, expected wall source)
    "plies_one_layer_labelled_note_2x6": (DrawingStyle(ply_layers=False), None, None, 5.5,
                                          "drawing_note"),
    "plies_two_layers_lines_unlabelled_default": (DrawingStyle(kinds=LINES, **QUIET), None,
                                                  None, 5.5, "default"),
    "plies_one_layer_lines_2x4_command_line_mm": (DrawingStyle(kinds=LINES, ply_layers=False,
                                                               units="mm"), "2x4", None, 3.5,
                                                  "command_line"),
    "note_2x4_studs_at_16": (DrawingStyle(ply_layers=False, lumber_note='2x4 STUDS @ 16" O.C.',
                                          general_note="HEADERS (2) 2x10 U.N.O."), None, None,
                             3.5, "drawing_note"),
    "metric_note_38x140_cm": (DrawingStyle(units="cm", lumber_note="38x140 C24 @ 600 c/c",
                                           general_note="LINTEL 2-45x240"), None, None,
                              140 / 25.4, "drawing_note"),
    "site_config_2x4_beats_note": (DrawingStyle(), None, DesignSettings(lumber="2x4"), 3.5,
                                   "site_config"),
    "rotated_30_plies_one_layer": (DrawingStyle(rotation_deg=30.0, ply_layers=False), None,
                                   None, 5.5, "drawing_note"),
    "sideways_in_feet_metric_cli": (DrawingStyle(rotation_deg=90.0, units="foot"), "38x89",
                                    None, 89 / 25.4, "command_line"),
    "upside_down_mirrored_block": (DrawingStyle(nest=True, mirror_y=True, ply_layers=False),
                                   None, None, 5.5, "drawing_note"),
}


@pytest.mark.parametrize("name", sorted(STYLES))
def test_drafting_style_imports_the_reference_exactly(tmp_path, name):
    style, cli, site, depth, source = STYLES[name]
    design = import_design(draw(tmp_path, reference_wall(), style), site, lumber=cli)
    assert_reference(design, depth)
    assert design.construction_constants["lumber_source"] == source
    assert design.construction_constants["wall_depth_in"] == pytest.approx(depth, abs=1e-3)
    assert design.by_id()["stud_1"].model_extra["lumber"]["source"] == source
    assert "PLY_OUTLINES" in codes(design) or "PLY_LAYERS" in codes(design)
    if style.rotation_deg or style.mirror_y:
        assert ("MIRRORED" if style.mirror_y else "ROTATED") in codes(design)


def test_near_coincident_ply_outlines_are_one_member(tmp_path):
    path = draw(tmp_path, reference_wall(), DrawingStyle(ply_layers=False, **QUIET))
    doc = ezdxf.readfile(path)
    outlines = [e for e in doc.modelspace().query("LWPOLYLINE[layer=='HEADER']")]
    assert len(outlines) == 2
    outlines[1].set_points([(x + 0.012, y - 0.012) for x, y in outlines[1].get_points("xy")])
    doc.saveas(path)
    design = import_design(path)
    assert_reference(design, 5.5)
    assert "NEAR_COINCIDENT" in codes(design)


def _one_header_outline(tmp_path):
    """The reference drawn quietly with its second header ply's outline taken out."""
    path = draw(tmp_path, reference_wall(), DrawingStyle(**QUIET))
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    for e in list(msp.query("LWPOLYLINE[layer=='HEADER_PLY2']")):
        msp.delete_entity(e)
    return path, doc, msp


def test_single_outline_labelled_plies_and_member_label_sizes_only_its_member(tmp_path):
    path, doc, msp = _one_header_outline(tmp_path)
    msp.add_text("(2) 2x10 HDR", height=1.2).set_placement((130, 71.5))  # beside the header
    msp.add_text("2x4", height=1.2).set_placement((24, 40))  # on stud_2
    msp.add_text("2x6 STUDS @ 24 O.C.", height=3).set_placement((0, -40))
    doc.saveas(path)
    design = import_design(path)
    by_id = design.by_id()
    assert by_id["window_1_header_layer_2"].geometry.z_range == [1.5, 3.0]
    assert by_id["window_1_header_layer_1"].model_extra["lumber"]["size"] == "2x10"
    assert by_id["stud_2"].geometry.z_range == [0.0, 3.5]
    assert by_id["stud_2"].model_extra["lumber"] == {"size": "2x4", "depth_in": 3.5,
                                                      "source": "drawing_label"}
    assert by_id["stud_3"].geometry.z_range == [0.0, 5.5]
    assert design.construction_constants["lumber"] == "2x6"
    assert {"PLY_LABEL", "LUMBER_MEMBER"} <= set(codes(design))


def test_ply_label_contradicting_the_outlines_is_logged_and_outlines_win(tmp_path):
    spec = reference_wall()
    spec.openings[0].header_plies = 3
    path = draw(tmp_path, spec, DrawingStyle(ply_layers=False, **QUIET))
    doc = ezdxf.readfile(path)
    doc.modelspace().add_text("(2) 2x10", height=1.2).set_placement((130, 65.5))
    doc.saveas(path)
    design = import_design(path, lumber="2x6")
    headers = sorted(c.component_id for c in design.components if c.type == "header")
    assert headers == [f"window_1_header_layer_{i}" for i in (1, 2, 3)]
    assert design.by_id()["window_1_header_layer_3"].geometry.z_range == [3.0, 4.5]
    assert set(design.by_id()["window_1_header_layer_3"].prerequisites) == {"window_1_header_layer_2"}
    conflict = [e for e in design.construction_constants["import_audit"]
                if e["code"] == "PLY_LABEL_CONFLICT"]
    assert conflict and "3 outlines" in conflict[0]["message"]


@pytest.mark.parametrize("ply_layers", [False, True])
def test_two_coincident_studs_are_refused_naming_both_handles(tmp_path, ply_layers):
    path = draw(tmp_path, reference_wall(), DrawingStyle(kinds=POLYS, **QUIET))
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    stud = next(e for e in msp.query("LWPOLYLINE") if e.closed and
                abs(min(p[0] for p in e.get_points("xy")) - 23.25) < 1e-6)
    copy = msp.add_lwpolyline(stud.get_points("xy"), close=True,
                              dxfattribs={"layer": "STUDS2" if ply_layers else stud.dxf.layer})
    doc.saveas(path)
    with pytest.raises(BadInputError) as info:
        import_design(path)
    line = info.value.one_line()
    assert stud.dxf.handle in line and copy.dxf.handle in line and "stud" in line


def test_sheathing_and_hidden_layers_are_ignored_and_logged(tmp_path):
    path = draw(tmp_path, reference_wall())
    doc = ezdxf.readfile(path)
    doc.layers.add("OSB_SHEATHING")
    doc.layers.add("HIDDEN_LINES", linetype="HIDDEN")
    msp = doc.modelspace()
    for x in (0, 48, 96, 144, 192):
        msp.add_lwpolyline([(x, 0), (x + 48, 0), (x + 48, 97.125), (x, 97.125)], close=True,
                           dxfattribs={"layer": "OSB_SHEATHING"})
    msp.add_lwpolyline([(10, 30), (11.5, 30), (11.5, 80), (10, 80)], close=True,
                       dxfattribs={"layer": "HIDDEN_LINES"})
    doc.saveas(path)
    design = import_design(path)
    assert_reference(design, 5.5)
    ignored = [e["message"] for e in design.construction_constants["import_audit"]
               if e["code"] == "IGNORED_LAYER"]
    assert any("OSB_SHEATHING" in m for m in ignored) and any("HIDDEN_LINES" in m for m in ignored)


def test_polyline_with_arcs_is_refused_where_a_member_is_drawn_and_ignored_elsewhere(tmp_path):
    path = draw(tmp_path, reference_wall(), DrawingStyle(kinds=POLYS, **QUIET))
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0, 0, 0, 0), (3, 0, 0, 0, 0.4), (3, 3, 0, 0, 0)],
                       format="xyseb", dxfattribs={"layer": "DOOR_SWING"})  # a swing: ignored
    doc.saveas(path)
    assert_reference(import_design(path), 5.5)
    stud = next(e for e in msp.query("LWPOLYLINE") if e.closed and
                abs(min(p[0] for p in e.get_points("xy")) - 47.25) < 1e-6)
    pts = [tuple(p) for p in stud.get_points("xyseb")]
    pts[1] = (*pts[1][:4], 0.2)
    stud.set_points(pts, format="xyseb")
    doc.saveas(path)
    with pytest.raises(BadInputError) as info:
        import_design(path)
    assert stud.dxf.handle in info.value.one_line() and "arc" in info.value.one_line()


@pytest.mark.parametrize("rotation", [0.0, 90.0])
def test_a_row_of_blocking_is_typed_and_does_not_turn_the_wall(tmp_path, rotation):
    from appliance.design.walls import WallSpec
    from tests.design.helpers import footprints_match

    spec = WallSpec(length=96, height=97.125, spacing=16, blocking_y=48.0)  # 6 blocks, 7 studs
    design = import_design(draw(tmp_path, spec, DrawingStyle(rotation_deg=rotation, **QUIET)),
                           lumber="2x4")
    assert footprints_match(design, spec)
    blocks = [c for c in design.components if c.type == "blocking"]
    assert [c.component_id for c in blocks] == [f"blocking_{i}" for i in range(1, 7)]
    studs = {c.component_id: c for c in design.components if c.type == "stud"}
    for b in blocks:
        assert len(b.prerequisites) == 2 and set(b.prerequisites) <= set(studs)
        assert b.geometry.z_range == [0.0, 3.5]


def test_dbl_label_on_a_plate_drawn_as_two_bands_agrees_and_2_2x10_is_two_plies(tmp_path):
    path, doc, msp = _one_header_outline(tmp_path)
    msp.add_text("2-2x10 HDR", height=1.2).set_placement((130, 65.5))
    msp.add_text("DBL TOP PL", height=1.2).set_placement((60, 96.4))
    doc.saveas(path)
    design = import_design(path)
    assert_reference(design, 5.5)
    assert "PLY_LABEL" in codes(design) and "PLY_LABEL_CONFLICT" not in codes(design)


def test_corner_assembly_with_a_flat_stud_beside_the_end_stud(tmp_path):
    from appliance.design import walls
    from appliance.design.authoring import write_drawing

    members = [m for m in walls.build_wall(walls.WallSpec(length=96, height=97.125, spacing=16))
               if not (m.role == "stud" and abs(min(p[0] for p in m.corners) - 15.25) < 1e-6)]
    members.append(walls.WallMember(walls.rect(1.5, 1.5, 7.0, 94.125), "stud", "STUD"))
    design = import_design(write_drawing(members, tmp_path / "corner.dxf", DrawingStyle(**QUIET)))
    by_id = design.by_id()
    assert by_id["stud_1"].geometry.bounding_box == [0.0, 1.5, 1.5, 94.125]
    assert by_id["stud_2"].geometry.bounding_box == [1.5, 1.5, 7.0, 94.125]
    assert by_id["stud_2"].geometry.z_range == [0.0, 1.5]  # laid flat
    assert by_id["stud_1"].geometry.z_range == [0.0, 5.5]
    assert {"FLAT_STUD", "DOUBLE_STUD"} <= set(codes(design))
    assert "stud_2" in by_id["top_plate_layer_1"].prerequisites
