import numpy as np

from appliance.perception.geometry import DesignRaster, backproject, height_above_table
from appliance.perception.paper import (
    covered_span,
    fit_rectangles,
    split_side_by_side,
    strip_rectangles,
)
from appliance.perception.primitives import polygon_coverage
from appliance.perception.refinement import merge_side_by_side, plausible, shape_of
from appliance.perception.segmentation import lumber_like
from appliance.perception.tracking import Tracker


def _box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def test_height_above_table_reads_member_tops_from_depth(frame):
    K, T = frame.camera.K(), frame.camera.T()
    h = height_above_table(frame.depth_m(), K, T)
    pts = backproject(frame.depth_m(), K, T)
    assert np.allclose(np.nanmedian(h), np.nanmedian(pts[..., 2]), atol=0.01)
    assert np.nanmax(h) < 0.2 and np.nanmin(h) > -0.1


def test_raster_round_trip_is_exact():
    r = DesignRaster.around((0, 0, 240, 97.125), 12, 4.0)
    pts = np.array([[0, 0], [240, 97.125], [120.5, 33.3]])
    assert np.allclose(r.to_design(r.to_px(pts)), pts)


def test_lumber_prior_accepts_wood_and_rejects_grey_and_blue():
    lab = np.array([[[70, 8, 30], [50, 0, 0], [45, 10, -40]]], np.float32)
    assert lumber_like(lab).tolist() == [[True, False, False]]


def test_thin_member_strip_gives_one_rectangle_on_pixel_edges():
    mask = np.zeros((80, 200), bool)
    mask[30:36, 20:180] = True  # a plate 6 px wide, 160 px long
    mask[36, 60] = mask[29, 100] = True  # specks on its border do not widen it
    rects = strip_rectangles(mask, 0.0, 40, 32, 12, 20, 5)
    assert len(rects) == 1
    s = shape_of(rects[0])
    assert abs(s.width - 6) < 0.01 and abs(s.length - 160) < 0.01 and s.angle % 180 < 1e-6


def test_strip_rectangle_follows_the_raster_cell_convention():
    # cell c spans [c, c+1) in raster coordinates (DesignRaster.to_px / cell_centres_in)
    r = DesignRaster.around((0, 0, 50, 20), 0, 4.0)
    mask = np.zeros((r.height, r.width), bool)
    mask[30:36, 20:180] = True  # rows 30-35, columns 20-179
    rect = strip_rectangles(mask, 0.0, 40, 32, 12, 20, 5)[0]
    inches = r.to_design(rect)
    assert np.allclose(np.sort(inches[:, 0])[[0, -1]], [5, 45], atol=0.01)
    assert np.allclose(np.sort(inches[:, 1])[[0, -1]], [11, 12.5], atol=0.01)


def test_polygon_coverage_follows_the_raster_cell_convention():
    # cell c spans [c, c+1) in raster coordinates (DesignRaster.to_px / cell_centres_in)
    mask = np.zeros((80, 200), bool)
    mask[30:36, 20:180] = True  # rows 30-35, columns 20-179
    box = _box(20.2, 30.2, 179.8, 35.8)  # holds the centres of exactly the strip's cells
    # (fillPoly at integer vertices would also take column 180 and row 36)
    assert polygon_coverage(mask, box) == 1.0
    assert polygon_coverage(~mask, box) == 0.0


def test_king_stud_beside_shorter_trimmers_splits_where_their_ends_step():
    ys, xs = np.mgrid[0:370, 0:18]
    keep = (xs >= 12) | (ys >= 130)  # columns 0-11 (two trimmers) end 130 px short
    cells = np.column_stack([xs[keep], ys[keep]]).astype(np.float32)
    rects = sorted(fit_rectangles(cells, min_bins=6), key=lambda r: r[:, 0].mean())
    assert [round(shape_of(r).width) for r in rects] == [12, 6]
    assert [round(shape_of(r).length) for r in rects] == [240, 370]


def test_blob_of_king_and_trimmers_is_split_along_its_own_axis(design):
    polys = [(c.component_id, np.array(c.geometry.corners)) for c in design.components]
    blob = _box(100, 1.5, 104.5, 60.875)
    pieces = split_side_by_side([blob], polys, 1.0)
    xs = sorted(round(shape_of(p).center[0], 2) for p in pieces)
    assert xs == [100.75, 102.25, 103.75]
    turned = split_side_by_side([blob @ np.array([[1, 0.02], [-0.02, 1]])], polys, 1.0)
    assert len(turned) == 3 and all(abs(shape_of(p).angle - shape_of(turned[0]).angle) < 1e-6
                                    for p in turned)  # the pieces keep the blob's own turn


def test_king_and_trimmer_read_as_one_strip_get_their_own_lengths(design):
    # one strip over the king stud (x 100-101.5, full height) and a trimmer (x 101.5-103,
    # up to y 60.9): each part keeps the span its own cells cover
    polys = [(c.component_id, np.array(c.geometry.corners)) for c in design.components
             if c.component_id in ("window_1_king_stud_left", "window_1_trimmer_left_1")]
    r = DesignRaster.around((90, 0, 110, 97), 0, 4.0)
    mask = np.zeros((r.height, r.width), bool)
    xs, ys = r.cell_centres_in()
    mask[(xs >= 100) & (xs < 101.5) & (ys >= 1.5) & (ys < 94.125)] = True
    mask[(xs >= 101.5) & (xs < 103) & (ys >= 1.5) & (ys < 60.875)] = True
    strip = _box(100, 1.5, 103, 94.125)
    spans = [lambda part: covered_span(part, mask, r)]
    pieces = sorted(split_side_by_side([strip], polys, 1.0, spans),
                    key=lambda p: shape_of(p).center[0])
    assert np.allclose([shape_of(p).length for p in pieces], [92.625, 59.375], atol=0.25)
    assert abs(pieces[1][:, 1].min() - 1.5) <= 0.25 and abs(pieces[1][:, 1].max() - 60.875) <= 0.25


def test_a_header_read_as_two_strips_side_by_side_is_one_rectangle(design):
    polys = [(c.component_id, np.array(c.geometry.corners)) for c in design.components]
    header = next(np.array(c.geometry.corners) for c in design.components
                  if c.component_id == "window_1_header_layer_2")
    hs = shape_of(header)
    y0, y1 = header[:, 1].min(), header[:, 1].max()
    x0, x1 = header[:, 0].min(), header[:, 0].max()
    halves = [_box(x0 + 0.5, y0, x1 - 0.5, y0 + 4.5), _box(x0, y0 + 4.7, x1, y1)]
    merged = merge_side_by_side(halves, polys, 1.0)
    assert len(merged) == 1 and abs(shape_of(merged[0]).width - hs.width) < 0.05
    studs = [_box(0, 1.5, 1.5, 94), _box(24 - 0.75, 1.5, 24.75, 94)]  # two members: kept
    assert len(merge_side_by_side(studs, polys, 1.0)) == 2


def test_shape_no_member_has_is_implausible(design):
    sizes = [(shape_of(np.array(c.geometry.corners)).width,
              shape_of(np.array(c.geometry.corners)).length) for c in design.components]
    assert plausible(_box(0, 0, 1.5, 60), sizes, 1.0, 6)
    assert not plausible(_box(0, 0, 6.5, 60), sizes, 1.0, 6)  # 6.5 in wide: no member
    assert not plausible(_box(0, 0, 1.5, 3), sizes, 1.0, 6)  # too short


def test_tracker_keeps_ids_and_holds_an_occluded_member():
    tr = Tracker(keep_frames=2)
    a, b = _box(0, 0, 1.5, 90), _box(20, 0, 21.5, 90)
    first = tr.update([a, b])
    second = tr.update([b + 0.1, a - 0.1])
    assert [n for n, _, _ in first] == [n for n, _, _ in second] == [0, 1]
    ids_b = {n for n, c, _ in second if c[:, 0].mean() > 10}
    held = tr.update([b], occluded=[True, False])
    assert {n for n, _, h in held if h} == {0} and {n for n, _, h in held if not h} == ids_b
    gone = tr.update([b], occluded=[False, False])
    assert [n for n, _, _ in gone] == [1]
