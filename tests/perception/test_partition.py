"""The product pipeline: true-position heights, design-partition rectangles, foreign blobs."""

import dataclasses

import numpy as np
import pytest

from appliance.perception.depth_shift import top_footprints
from appliance.perception.geometry import INCH, DesignRaster, centres_inside
from appliance.perception.model import Perception, Rectangle
from appliance.perception.partition import MemberShape, foreign_rectangles
from appliance.perception.pipeline import member_tops_m, perceive
from appliance.perception.scoring import score_frame
from appliance.perception.surface import Surface, measure_surface
from tests.perception.synth import camera_pose, render

ALL_BUT_INNER_TRIMMERS = {"window_1_trimmer_left_2", "window_1_trimmer_right_2",
                          "window_1_sill_plate", "window_1_cripple_down_1",
                          "window_1_cripple_down_2"}


def _truth(design, installed):
    return {"installed": sorted(installed), "visible": {c: 1.0 for c in installed}}


@pytest.fixture(scope="module")
def partial(design):
    installed = {c.component_id for c in design.components} - ALL_BUT_INNER_TRIMMERS
    installed -= {"window_1_header_layer_2"}
    T = camera_pose(3.9, target=(2.6, 1.0), tilt_deg=6, yaw_deg=-2)  # far off-centre members
    return installed, render(design, installed, T=T, seed=4, depth_noise_m=0.015)


def test_side_by_side_layers_come_out_one_rectangle_each(design, partial):
    installed, frame = partial
    p = perceive(frame, design, profile="indoor")
    score, details = score_frame(design, p, _truth(design, installed))
    assert score.recall == 1.0, details["missed"]
    assert score.precision == 1.0, details["false"]  # no rectangle on an absent inner trimmer


def test_depth_misregistered_by_two_pixels_is_realigned(design, partial):
    installed, frame = partial
    shifted = dataclasses.replace(frame, depth=np.roll(frame.depth, 2, axis=1))  # 2 px right
    p = perceive(shifted, design, profile="indoor")
    assert p.model_extra["depth_offset_px"] == [2, 0]
    score, details = score_frame(design, p, _truth(design, installed))
    assert score.recall == 1.0 and score.precision == 1.0, details


@pytest.mark.parametrize("shift", [(2, 0), (-2, 0), (0, 0)])
def test_depth_shift_is_found_in_camera_pixels(design, partial, shift):
    _, frame = partial
    K, T = frame.camera.K(), frame.camera.T()
    depth = np.roll(np.roll(frame.depth_m(), shift[0], axis=1), shift[1], axis=0)
    raster = DesignRaster.around(design.extent(), 12.0, 4.0)
    tops = member_tops_m(design)
    surf = measure_surface(depth, K, T, raster, tops, 1.25 * INCH, top_footprints(design, max(tops)),
                           0.8 * INCH)
    assert surf.offset == shift  # camera pixels (the raster moves ~1.7 cells per 2 px here)


def _surface(raster, heights):
    levels = [0.0, 1.5 * INCH, 5.5 * INCH]
    at = {lv: np.abs(heights - lv) <= 0.7 * INCH for lv in levels}
    return Surface(levels, dict.fromkeys(levels, heights), at, heights,
                   np.ones(heights.shape, bool))


def test_a_polygon_n_cells_wide_covers_n_cells():
    # the far-edge model lies where the boards' edges lie (fillPoly takes a cell more on
    # the right and bottom, which read as a one-cell erosion of every such far edge)
    for x0, y0 in ((48.0, 2.0), (48.2, 2.2), (47.6, 1.6)):
        m = centres_inside((12, 70), np.array([[x0, y0], [x0 + 6, y0], [x0 + 6, y0 + 6],
                                                [x0, y0 + 6]]))
        assert m.any(axis=0).sum() == 6 and m.any(axis=1).sum() == 6 and m.sum() == 36


def test_depth_shift_is_found_under_a_crews_lay(design):
    # every board laid up to 0.5 in and 2 deg off its mark, a 2 px / -1 px misregistration:
    # the boards' own offsets do not pull the shift (the old length-weighted vote was 2 px
    # or more off on 89 of 446 bench_placement-style dev frames)
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import PlacementSpec, random_scene

    tops = member_tops_m(design)
    raster = DesignRaster.around(design.extent(), 12.0, 4.0)
    got = []
    for seed in (3, 4, 5):
        scene = random_scene(seed, "indoor").model_copy(update={
            "placement": PlacementSpec(crew=True, slip_share=0.0), "reported_pose": "true"})
        frame = render_frame(design, set(design.ids()), scene)
        K, T = frame.camera.K(), frame.camera.T()
        for shift in ((2, -1), (-2, 1)):
            depth = np.roll(np.roll(frame.depth_m(), shift[0], axis=1), shift[1], axis=0)
            base = measure_surface(frame.depth_m(), K, T, raster, tops, 1.25 * INCH,
                                   top_footprints(design, max(tops)), 0.8 * INCH).offset
            surf = measure_surface(depth, K, T, raster, tops, 1.25 * INCH,
                                   top_footprints(design, max(tops)), 0.8 * INCH)
            got.append((surf.offset[0] - base[0] - shift[0], surf.offset[1] - base[1] - shift[1]))
    assert all(abs(dx) <= 1 and abs(dy) <= 1 for dx, dy in got), got


def test_foreign_blobs_survive_only_with_a_member_shape_and_height():
    raster = DesignRaster(0.0, 60.0, 4.0, 240, 240)
    h = np.zeros((240, 240), np.float32)
    h[20:140, 20:26] = 5.5 * INCH  # 30 x 1.5 in at 5.5 in: a stud-like loose board
    h[20:120, 80:102] = 1.5 * INCH  # 25 x 5.5 in at 1.5 in: an offcut lying flat
    h[20:140, 150:156] = np.linspace(0, 8 * INCH, 120, dtype=np.float32)[:, None]  # leaning
    h[160:230, 20:200] = 40 * INCH  # a person, far above the table
    shapes = [MemberShape(1.5, 92.6, 5.5 * INCH), MemberShape(9.25, 57.0, 1.5 * INCH)]
    rects = foreign_rectangles(_surface(raster, h), raster, np.zeros(h.shape, bool),
                               np.ones(h.shape, bool), shapes, table_tol_m=INCH,
                               width_tol_in=1.0, min_length_in=12.0, tol_m=1.6 * INCH)
    assert len(rects) == 1
    xs = rects[0][:, 0]
    assert 4.5 < xs.min() < 5.5 and 6 < xs.max() < 7.2


def test_a_second_rectangle_on_one_member_is_a_false_positive(design):
    stud = next(c for c in design.components if c.component_id == "stud_2")
    corners = [list(map(float, p)) for p in stud.geometry.corners]
    rect = {"corners": corners, "center": [24.0, 47.8], "size": [92.6, 1.5],
            "orientation_deg": 90.0}
    p = Perception(design="x", profile="indoor",
                   rectangles=[Rectangle(id="P0", **rect), Rectangle(id="P1", **rect)])
    score, _ = score_frame(design, p, {"installed": ["stud_2"], "visible": {"stud_2": 1.0}})
    assert (score.hit, score.want, score.good, score.total) == (1, 1, 1, 2)


def test_a_visible_layer_takes_the_rectangle_of_its_stack_before_a_hidden_one(design):
    """Both header plies are installed; the rectangle on the stack is the visible top ply's."""
    top = next(c for c in design.components if c.component_id == "window_1_header_layer_2")
    corners = [list(map(float, p)) for p in top.geometry.corners]
    p = Perception(design="x", profile="indoor", rectangles=[Rectangle(
        id="P0", corners=corners, center=[130.0, 65.5], size=[57.0, 9.25], orientation_deg=0.0)])
    truth = {"installed": ["window_1_header_layer_1", "window_1_header_layer_2"],
             "visible": {"window_1_header_layer_1": 0.01, "window_1_header_layer_2": 0.98},
             # the lower ply lies a little more squarely on the rectangle (larger overlap)
             "placement": {"window_1_header_layer_2": {"corners": (np.asarray(
                 top.geometry.corners) + [0.2, 0.1]).tolist()}}}
    score, details = score_frame(design, p, truth)
    assert (score.hit, score.want, score.good, score.total) == (1, 1, 1, 1), details
