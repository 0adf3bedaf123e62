"""Non-member geometry a real shop drawing carries does not add, drop or change members."""

from __future__ import annotations

import ezdxf
import pytest

from appliance.design.authoring import DrawingStyle
from appliance.design.importer import import_design
from appliance.design.walls import reference_wall
from tests.design.helpers import draw, footprints_match
from tests.fixtures.reference_frame import PREREQUISITES


@pytest.fixture()
def messy(tmp_path):
    path = draw(tmp_path, reference_wall(), DrawingStyle())
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    doc.linetypes.add("CENTER", pattern=[2.0, 1.25, -0.25, 0.25, -0.25])
    doc.layers.add("GRID", linetype="CENTER")
    for x in (0, 60, 120, 180, 240):  # dashed grid lines through the whole frame
        msp.add_line((x + 0.75, -20), (x + 0.75, 120), dxfattribs={"layer": "GRID"})
    msp.add_line((-20, 65.0), (260, 65.0), dxfattribs={"layer": "0", "linetype": "CENTER"})
    # a label box in an empty bay, a rough-opening symbol and exploded dimension lines
    msp.add_lwpolyline([(30, 40), (40, 40), (40, 43), (30, 43)], close=True)
    msp.add_lwpolyline([(104.5, 27), (155.5, 27), (155.5, 60.875), (104.5, 60.875)], close=True,
                       dxfattribs={"layer": "TEXT"})
    msp.add_line((104.5, 27), (155.5, 60.875), dxfattribs={"layer": "TEXT"})
    for x in (0.0, 1.5):
        msp.add_line((x, -2), (x, -8), dxfattribs={"layer": "DIMS"})
    msp.add_line((0, -6), (1.5, -6), dxfattribs={"layer": "DIMS"})
    # title-block rows 1.5 apart, far from the frame
    for k in range(4):
        msp.add_line((300, -40 + 1.5 * k), (360, -40 + 1.5 * k), dxfattribs={"layer": "TITLE"})
    for x in (300, 360):
        msp.add_line((x, -40), (x, -35.5), dxfattribs={"layer": "TITLE"})
    doc.saveas(path)
    return path


def test_grid_labels_symbols_and_title_rows_are_ignored(messy):
    design = import_design(messy)
    assert footprints_match(design, reference_wall())
    for c in design.components:
        assert set(c.topology.prerequisites) == PREREQUISITES[c.component_id], c.component_id


def test_outline_with_extra_collinear_vertices_is_still_one_member(tmp_path):
    path = draw(tmp_path, reference_wall(), DrawingStyle())
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    plate = next(e for e in msp.query("LWPOLYLINE[layer=='PLATES']")
                 if abs(e.get_points("xy")[0][1]) < 1e-9)
    plate.set_points([(0, 0), (120, 0), (240, 0), (240, 1.5), (120, 1.5), (0, 1.5)], format="xy")
    plate.closed = True
    doc.saveas(path)
    design = import_design(path)
    assert footprints_match(design, reference_wall())
