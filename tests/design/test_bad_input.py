"""Every kind of bad drawing is a one-line BadInputError naming the file (CLI exit 2)."""

from __future__ import annotations

from pathlib import Path

import ezdxf
import pytest

from appliance.design.authoring import DrawingStyle, write_drawing
from appliance.design.importer import import_design
from appliance.design.topology import check_acyclic
from appliance.design.walls import WallMember, WallSpec, build_wall, rect
from appliance.errors import BadInputError

REFERENCE = Path(__file__).resolve().parents[2] / "configs" / "designs" / "reference-frame.dxf"
PLAIN = WallSpec(length=96, height=97.125, spacing=16, top_plies=1)
POLYS = {k: "lwpolyline" for k in ("plate", "stud", "opening", "header", "brace")}


def _fails(path: Path, *words: str) -> str:
    with pytest.raises(BadInputError) as info:
        import_design(path)
    line = info.value.one_line()
    assert "\n" not in line and str(path) in line
    for word in words:
        assert word in line, line
    return line


def _save(doc, path: Path) -> Path:
    doc.saveas(path)
    return path


def test_empty_drawing_is_rejected(tmp_path):
    _fails(_save(ezdxf.new(), tmp_path / "empty.dxf"), "empty")


def test_drawing_with_only_text_is_rejected(tmp_path):
    doc = ezdxf.new()
    doc.modelspace().add_text("STUD", height=2)
    doc.modelspace().add_mtext("NOTES")
    _fails(_save(doc, tmp_path / "text.dxf"), "only annotation")


def test_truncated_file_is_rejected(tmp_path):
    data = REFERENCE.read_bytes()
    path = tmp_path / "truncated.dxf"
    path.write_bytes(data[: len(data) // 2])
    _fails(path, "not a readable DXF")


def test_file_that_is_not_a_dxf_is_rejected(tmp_path):
    path = tmp_path / "photo.dxf"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8)
    _fails(path, "not a DXF")


def test_missing_file_is_rejected(tmp_path):
    _fails(tmp_path / "nope.dxf", "no such file")


def test_lines_that_form_no_member_are_rejected(tmp_path):
    doc = ezdxf.new()
    msp = doc.modelspace()
    for p, q in [((0, 0), (100, 0)), ((0, 0), (50, 80)), ((100, 0), (50, 80)), ((10, 40), (90, 40))]:
        msp.add_line(p, q)
    _fails(_save(doc, tmp_path / "triangle.dxf"), "no framing member")


def test_parallel_lines_without_end_caps_form_no_member(tmp_path):
    doc = ezdxf.new()
    msp = doc.modelspace()
    msp.add_line((0, 0), (0, 90))
    msp.add_line((1.5, 0), (1.5, 90))
    _fails(_save(doc, tmp_path / "rails.dxf"), "no framing member")


def test_open_polyline_member_is_rejected(tmp_path):
    members = build_wall(PLAIN)
    path = write_drawing(members, tmp_path / "open.dxf", DrawingStyle(kinds=POLYS))
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    stud = next(e for e in msp.query("LWPOLYLINE") if e.closed and abs(
        e.get_points("xy")[0][0] - 15.25) < 1e-6)
    stud.closed = False
    _fails(_save(doc, path), "open polyline", stud.dxf.handle)


def test_same_member_drawn_twice_on_one_layer_is_rejected(tmp_path):
    members = build_wall(PLAIN)
    members.append(WallMember(rect(15.25, 1.5, 16.75, 95.625), "stud", "STUD"))
    path = write_drawing(members, tmp_path / "dup.dxf", DrawingStyle(kinds=POLYS))
    _fails(path, "duplicate")


def test_shifted_duplicate_member_is_rejected(tmp_path):
    members = build_wall(PLAIN)
    members.append(WallMember(rect(16.0, 1.5, 17.5, 95.625), "stud", "STUD"))
    path = write_drawing(members, tmp_path / "shifted.dxf", DrawingStyle(kinds=POLYS))
    _fails(path, "overlaps other members")


def test_cyclic_assembly_rules_are_rejected_with_the_cycle_named():
    with pytest.raises(BadInputError) as info:
        check_acyclic({"a": ["b"], "b": ["c"], "c": ["a"], "d": []}, "wall.dxf")
    assert "cycle" in info.value.one_line() and "a -> " in info.value.one_line()


def test_title_block_and_dimensions_alone_are_not_a_frame(tmp_path):
    doc = ezdxf.new(setup=True)
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (400, 0), (400, 200), (0, 200)], close=True)
    msp.add_linear_dim(base=(0, -10), p1=(0, 0), p2=(240, 0), dimstyle="EZDXF").render()
    msp.add_text("GABLE WALL", height=3)
    _fails(_save(doc, tmp_path / "border.dxf"), "no framing member")
