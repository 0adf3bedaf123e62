import numpy as np

from appliance.perception import primitives as prim
from appliance.perception.geometry import DesignRaster, backproject, height_above_table
from appliance.perception.refinement import plausible, shape_of, split_by_design
from appliance.perception.segmentation import level_tolerances, lumber_like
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


def test_header_levels_get_tolerances_that_do_not_overlap():
    tols = level_tolerances([0.038, 0.076, 0.14], 0.04)
    assert tols[0] < 0.038 / 2 and tols[1] < 0.019 and tols[2] <= 0.04


def test_lumber_prior_accepts_wood_and_rejects_grey_and_blue():
    lab = np.array([[[70, 8, 30], [50, 0, 0], [45, 10, -40]]], np.float32)
    assert lumber_like(lab).tolist() == [[True, False, False]]


def test_thin_member_gives_two_edges_and_one_rectangle():
    mask = np.zeros((80, 200), bool)
    mask[30:36, 20:180] = True  # a plate 6 px wide, 160 px long
    edges = prim.edge_map(mask)
    segs = prim.hough_segments(edges, 12, 10, 10, prim.edge_polarity(mask, edges))
    lines = prim.merge_collinear(segs, 3, 3, 32, mask)
    assert len(lines) == 2
    rects = prim.pair_rectangles(lines, mask, 3, 40, 12)
    assert len(rects) == 1
    s = shape_of(rects[0])
    assert abs(s.width - 6) < 1 and abs(s.length - 160) < 3


def test_collinear_fragments_across_a_gap_merge_into_one_line():
    segs = np.array([[0, 10, 50, 10], [56, 10.5, 120, 10.4]], float)
    mask = np.zeros((30, 130), bool)
    mask[10:20, :] = True
    assert len(prim.merge_collinear(segs, 3, 2, 8, mask)) == 1
    assert len(prim.merge_collinear(segs, 3, 2, 4, mask)) == 2


def test_blob_of_king_and_trimmers_is_split_at_design_boundaries(design):
    polys = [(c.component_id, np.array(c.geometry.corners)) for c in design.components]
    blob = _box(100, 1.5, 104.5, 60.875)
    pieces = split_by_design([blob], polys, lambda r: 1.0, 0.6)
    xs = sorted(round(shape_of(p).center[0], 2) for p in pieces)
    assert xs == [100.75, 102.25, 103.75]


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
