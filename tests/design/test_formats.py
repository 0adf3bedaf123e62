"""BTLx (written by compas_timber) and IFC (written with ifcopenshell) walls import to the
same components as the equivalent DXF, member by member; bad files are one line, exit 2."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.cli import main
from appliance.design.importer import import_design
from appliance.design.walls import Opening, WallSpec, build_wall, reference_wall
from appliance.errors import BadInputError
from tests.design.helpers import draw
from tests.design.models import write_btlx, write_ifc

WALLS = {
    "reference_2x6": (reference_wall(), 5.5),
    "door_and_window_2x4_blocking": (WallSpec(length=168, height=97.125, spacing=16,
                                              blocking_y=48.0, double_ends=True, openings=[
                                                  Opening(36, 72, 0, 80, header_depth=9.25),
                                                  Opening(100, 136, 36, 60.875, header_plies=3,
                                                          trimmers=1, header_depth=7.25)]), 3.5),
}


#: (wall, file) pairs: every wall as BTLx and IFC; the reference also as BTLx lying flat
MODEL_FILES = [(w, f) for w in sorted(WALLS) for f in ("btlx", "ifc")] + [("reference_2x6",
                                                                           "lying.btlx")]


@pytest.fixture(scope="module")
def walls(tmp_path_factory):
    """Each wall's spec, depth, DXF import and model files, written once per module."""
    made: dict = {}

    def get(name: str):
        if name not in made:
            spec, depth = WALLS[name]
            tmp = tmp_path_factory.mktemp(name)
            lumber = {5.5: "2x6", 3.5: "2x4"}[depth]
            files = {"btlx": write_btlx(spec, depth, tmp / "wall.btlx"),
                     "ifc": write_ifc(spec, depth, tmp / "wall.ifc")}
            if (name, "lying.btlx") in MODEL_FILES:
                files["lying.btlx"] = write_btlx(spec, depth, tmp / "lying.btlx", lying=True)
            made[name] = spec, depth, import_design(draw(tmp, spec), lumber=lumber), files
        return made[name]

    return get


def assert_same_components(got, want, brace_tol: float = 0.01) -> None:
    """Ids, types, footprints (0.01 in), z ranges, layers and prerequisites member by member.

    compas_timber writes BTLx direction vectors with 3 decimals: over a 10 ft let-in brace
    that is up to 0.02 in at its far end (``brace_tol``)."""
    assert sorted(got.ids()) == sorted(want.ids())
    ref = want.by_id()
    for c in got.components:
        r = ref[c.component_id]
        assert c.type == r.type, c.component_id
        tol = brace_tol if c.type == "diagonal_brace" else 0.01
        assert np.allclose(sorted(map(tuple, c.geometry.corners)),
                           sorted(map(tuple, r.geometry.corners)), atol=tol), c.component_id
        assert np.allclose(c.geometry.z_range, r.geometry.z_range, atol=0.01), c.component_id
        assert (c.layer.group_id, c.layer.index) == (r.layer.group_id, r.layer.index)
        assert set(c.prerequisites) == set(r.prerequisites), c.component_id


@pytest.mark.parametrize("name, suffix", MODEL_FILES)
def test_model_imports_to_the_same_components_as_the_dxf(walls, name, suffix):
    spec, depth, dxf, files = walls(name)
    design = import_design(files[suffix])
    assert_same_components(design, dxf, 0.02 if suffix.endswith("btlx") else 0.01)
    assert design.construction_constants["lumber_source"] == "model"
    assert design.construction_constants["wall_depth_in"] == pytest.approx(depth, abs=0.01)
    codes = [e["code"] for e in design.construction_constants["import_audit"]]
    assert "WALL_PLANE" in codes and "PLY_OUTLINES" in codes


@pytest.mark.parametrize("name", [n for n in sorted(WALLS) if WALLS[n][0].blocking_y is not None])
def test_blocking_and_double_studs_are_typed_with_their_prerequisites(walls, name):
    spec, depth, dxf, _ = walls(name)
    blocks = [c for c in dxf.components if c.type == "blocking"]
    assert [c.component_id for c in blocks] == [f"blocking_{i}" for i in range(1, len(blocks) + 1)]
    drawn = [m for m in build_wall(spec) if m.role == "blocking"]
    assert len(blocks) == len(drawn) >= 4
    by_id = dxf.by_id()
    for b in blocks:
        x0, y0, x1, y1 = b.geometry.bounding_box
        assert (y0, y1) == (48.0, 49.5) and b.geometry.z_range == [0.0, depth]
        ends = {cid for cid in b.prerequisites}
        assert len(ends) == 2
        for cid in ends:
            e = by_id[cid]
            assert e.type in {"stud", "king_stud"}
            assert abs(e.geometry.bounding_box[2] - x0) < 1e-6 or abs(e.geometry.bounding_box[0] - x1) < 1e-6
    assert [c.geometry.bounding_box[0] for c in dxf.components if c.type == "stud"][:2] == [0.0, 1.5]
    codes = [e["code"] for e in dxf.construction_constants["import_audit"]]
    assert {"BLOCKING", "DOUBLE_STUD"} <= set(codes)


@pytest.mark.parametrize("name", sorted(WALLS))
def test_lumber_on_the_command_line_overrides_the_model_depths(walls, name):
    design = import_design(walls(name)[3]["btlx"], lumber="2x8")
    stud = next(c for c in design.components if c.type == "stud")
    assert stud.geometry.z_range == [0.0, 7.25]
    assert stud.model_extra["lumber"]["source"] == "command_line"


BTLX_HEAD = '<?xml version="1.0"?><BTLx xmlns="https://www.design2machine.com" Version="2.0.0">'


def _part(n: int, length=1000.0, ref=(0, 0, 0), x=(1, 0, 0), y=(0, 1, 0), extra="") -> str:
    return (f'<Part SingleMemberNumber="{n}" Length="{length}" Width="38.1" Height="139.7" {extra}>'
            f'<Transformations><Transformation GUID="{{g{n}}}"><Position>'
            f'<ReferencePoint X="{ref[0]}" Y="{ref[1]}" Z="{ref[2]}"/>'
            f'<XVector X="{x[0]}" Y="{x[1]}" Z="{x[2]}"/><YVector X="{y[0]}" Y="{y[1]}" Z="{y[2]}"/>'
            '</Position></Transformation></Transformations></Part>')


STUD = _part(2, ref=(38.1, 0, 38.1), x=(0, 0, 1))  # standing on part 1, a plate
BAD_BTLX = {
    "truncated": (BTLX_HEAD + "<Project><Parts><Part", ["not well-formed XML", "line 1"]),
    "entities": ('<?xml version="1.0"?><!DOCTYPE BTLx [<!ENTITY a "aaaa">]><BTLx>&a;</BTLx>',
                 ["DTD or entities"]),
    "not_btlx": ('<?xml version="1.0"?><svg/>', ["not a BTLx", "svg"]),
    "no_parts": (BTLX_HEAD + '<Project Name="x"><Parts/></Project></BTLx>', ["no parts"]),
    "bad_length": (BTLX_HEAD + "<Project><Parts>" + _part(7, length="abc") +
                   "</Parts></Project></BTLx>", ["part 7", "numbers"]),
    "skew_vectors": (BTLX_HEAD + "<Project><Parts>" + _part(3, y=(1, 1, 0)) +
                     "</Parts></Project></BTLx>", ["part 3", "perpendicular"]),
    "far_part": (BTLX_HEAD + "<Project><Parts>" + _part(1) + STUD +
                 _part(9, ref=(0, 900, 0)) + "</Parts></Project></BTLx>", ["part 9", "outside the wall"]),
    "detached_part": (BTLX_HEAD + "<Project><Parts>" + _part(1) + STUD +
                      _part(5, ref=(5000, 0, 3000)) + "</Parts></Project></BTLx>",
                      ["part 5", "outside the wall"]),
    "tilted_part": (BTLX_HEAD + "<Project><Parts>" + _part(1) + STUD +
                    _part(4, ref=(100, 0, 38.1), x=(0.8, 0, 0.6), y=(-0.3, 0.866025, 0.4)) +
                    "</Parts></Project></BTLx>", ["part 4", "not in the wall plane"]),
}


@pytest.mark.parametrize("name", sorted(BAD_BTLX))
def test_bad_btlx_exits_2_naming_the_file_and_the_part(tmp_path, capsys, name):
    text, words = BAD_BTLX[name]
    path = tmp_path / f"{name}.btlx"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["design", "import", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and "Traceback" not in err
    for word in words:
        assert word in err, err
    assert not out.exists()


def test_bad_ifc_files_are_one_line(tmp_path):
    import ifcopenshell.api.project

    junk = tmp_path / "junk.ifc"
    junk.write_text("ISO-10303-21;\nHEADER;\nnonsense")
    with pytest.raises(BadInputError, match="not a readable IFC"):
        import_design(junk)
    empty = tmp_path / "empty.ifc"
    ifcopenshell.api.project.create_file(version="IFC4").write(str(empty))
    with pytest.raises(BadInputError, match="no parts"):
        import_design(empty)
