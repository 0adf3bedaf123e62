"""The renderer: depth at the right heights within the noise model, holes, people, truth."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.design.model import Design
from appliance.sim.buildorder import random_build_order
from appliance.sim.render import render_frame
from appliance.sim.render.sensor import depth_sigma
from appliance.sim.scene import SceneSpec
from appliance.workcell import load_workcell

INCH = 0.0254


def reference_design() -> Design:
    """The real import of the reference DXF when the importer is there, else the answer key."""
    try:
        from appliance.config import CONFIGS_DIR
        from appliance.design.importer import import_design

        return import_design(CONFIGS_DIR / "designs" / "reference-frame.dxf")
    except ImportError:
        from tests.fixtures.reference_frame import provisional_design

        return provisional_design()


@pytest.fixture(scope="module")
def design() -> Design:
    return reference_design()


def axis_pixels(frame, comp, z_m: float, n: int = 25) -> np.ndarray:
    """Pixels (rows, cols) along a member's centre line on its top face, via camera.json."""
    corners = np.asarray(comp.geometry.corners, float) * INCH
    c = corners.mean(axis=0)
    ang = np.radians(comp.geometry.orientation_deg)
    u = np.array([np.cos(ang), np.sin(ang)])
    half = comp.geometry.length * INCH / 2 - 0.05
    pts = c + np.linspace(-half, half, n)[:, None] * u
    P = np.c_[pts, np.full(n, z_m), np.ones(n)] @ frame.camera.T().T
    uv = P[:, :3] @ frame.camera.K().T
    cols = np.round(uv[:, 0] / uv[:, 2]).astype(int)
    rows = np.round(uv[:, 1] / uv[:, 2]).astype(int)
    return rows, cols


def median_valid(depth_m: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> float:
    """Median of the valid depth in a 3x3 neighbourhood of each pixel."""
    vals = []
    for r, c in zip(rows, cols, strict=True):
        patch = depth_m[r - 1:r + 2, c - 1:c + 2].ravel()
        vals.extend(patch[patch > 0])
    return float(np.median(vals))


def test_every_state_of_a_short_build_has_tables_and_member_tops_at_their_heights(design):
    order = random_build_order(design, np.random.default_rng(3))[:6]
    by_id = design.by_id()
    for step in range(len(order) + 1):
        installed = order[:step]
        frame = render_frame(design, installed, SceneSpec(seed=step))
        depth = frame.depth_m()
        h = frame.camera.T()[2, 3]
        sigma = float(depth_sigma(h, frame.camera.fx, "indoor"))
        assert 0.025 < sigma < 0.045  # a D435 at 3.8 m, 0.08 px subpixel: 3.6 cm
        for cid in design.ids():
            comp = by_id[cid]
            top = comp.geometry.z_range[1] * INCH
            if cid in installed and not _covered(design, cid, installed):
                rows, cols = axis_pixels(frame, comp, top)
                assert abs(median_valid(depth, rows, cols) - (h - top)) < 0.35 * sigma + 0.004, (step, cid)
            elif not any(_overlaps(by_id[o], comp) for o in installed):
                rows, cols = axis_pixels(frame, comp, 0.0)
                assert abs(median_valid(depth, rows, cols) - h) < 0.35 * sigma + 0.004, (step, cid)
        table = depth[(depth > h - 3 * sigma) & (depth < h + 3 * sigma)]
        assert abs(np.median(table) - h) < 0.005
        assert (frame.depth == 0).mean() > 0.005  # holes: stereo band, edges, dropouts


def _overlaps(a, b) -> bool:
    ax0, ay0, ax1, ay1 = a.geometry.bounding_box
    bx0, by0, bx1, by1 = b.geometry.bounding_box
    return min(ax1, bx1) - max(ax0, bx0) > 0.1 and min(ay1, by1) - max(ay0, by0) > 0.1


def _covered(design, cid, installed) -> bool:
    """Another installed member lies on top of this one (stacked header layer)."""
    by_id = design.by_id()
    me = by_id[cid]
    return any(o != cid and _overlaps(by_id[o], me)
               and by_id[o].geometry.z_range[0] >= me.geometry.z_range[1] - 1e-6 for o in installed)


def test_member_edges_have_holes_and_depth_noise_matches_the_model(design):
    frame = render_frame(design, design.ids(), SceneSpec(seed=5))
    depth = frame.depth_m()
    true = frame.meta["true_depth_m"]
    ok = (depth > 0) & (true > 0)
    err = depth[ok] - true[ok]
    sigma = float(depth_sigma(3.8, frame.camera.fx, "indoor"))
    robust = 1.4826 * np.median(np.abs(err - np.median(err)))
    assert 0.6 * sigma < robust < 1.6 * sigma
    import cv2

    jump = (cv2.dilate(true, np.ones((3, 3))) - cv2.erode(true, np.ones((3, 3)))) > 0.1
    near_edge = cv2.dilate(jump.astype(np.uint8), np.ones((5, 5))) > 0
    near_edge[:, :40] = False  # the stereo band at the left border is holes anyway
    far = ~near_edge
    far[:, :40] = False
    holes = frame.depth == 0
    assert holes[near_edge].mean() > 4 * holes[far].mean()
    assert holes[near_edge].mean() > 0.08


def test_ideal_render_has_exact_depth_and_no_holes_on_the_table(design):
    frame = render_frame(design, ["bottom_plate"], SceneSpec(seed=1, sensor_effects=False))
    rows, cols = axis_pixels(frame, design.by_id()["bottom_plate"], 5.5 * INCH)
    assert np.allclose(frame.depth_m()[rows, cols], 3.8 - 5.5 * INCH, atol=0.0011)
    assert frame.depth[360, 640] == 3800


def test_header_layer_two_hides_layer_one_from_above(design):
    ids = [i for i in design.ids() if "header" in i]
    assert len(ids) == 2
    both = render_frame(design, ids, SceneSpec(seed=2, sensor_effects=False))
    assert both.truth["visible"][ids[0]] < 0.05 and both.truth["visible"][ids[1]] > 0.95
    comp = design.by_id()[ids[0]]
    rows, cols = axis_pixels(both, comp, 3.0 * INCH)
    assert np.allclose(both.depth_m()[rows, cols], 3.8 - 3.0 * INCH, atol=0.0011)
    one = render_frame(design, ids[:1], SceneSpec(seed=2, sensor_effects=False))
    assert np.allclose(one.depth_m()[rows, cols], 3.8 - 1.5 * INCH, atol=0.0011)


def test_people_are_much_closer_to_the_camera_and_occlude_members(design):
    frame = render_frame(design, design.ids(), SceneSpec(seed=4, people=2, clutter=True))
    depth = frame.depth_m()
    near = (depth > 0) & (depth < 3.8 - 0.5)
    assert near.sum() > 2000
    assert min(frame.truth["visible"].values()) < 1.0
    assert frame.truth["people"] == 2 and frame.truth["clutter"] is True


def test_clean_full_frame_is_fully_visible_except_the_covered_header_layer(design):
    frame = render_frame(design, design.ids(), SceneSpec(seed=0))
    vis = frame.truth["visible"]
    assert set(vis) == set(design.ids())
    low = {k for k, v in vis.items() if v < 0.9}
    assert low == {k for k in design.ids() if k.endswith("header_layer_1")}


def test_render_is_deterministic_per_seed_and_varies_between_seeds(design):
    scene = SceneSpec(seed=9, clutter=True, people=1)
    a = render_frame(design, design.ids()[:10], scene)
    b = render_frame(design, design.ids()[:10], scene)
    assert np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth)
    c = render_frame(design, design.ids()[:10], scene.model_copy(update={"seed": 10}))
    assert not np.array_equal(a.color, c.color)


def test_default_camera_follows_the_contract_orientation_over_the_frame_centre(design):
    frame = render_frame(design, [], SceneSpec(seed=0))
    T = frame.camera.T()
    x0, y0, x1, y1 = (v * INCH for v in design.extent())
    assert np.allclose(T[:3, :3], np.diag([1, -1, -1]))
    assert np.allclose(T[:3, 3], [-(x0 + x1) / 2, (y0 + y1) / 2, 3.8])
    assert frame.color.shape == (720, 1280, 3) and frame.depth.dtype == np.uint16


def test_markers_are_detected_where_the_workcell_puts_them_even_tilted(design):
    import cv2

    wc = load_workcell()
    scene = SceneSpec(seed=6, camera={"height_m": 3.65, "tilt_deg": 6, "tilt_azimuth_deg": 40,
                                      "yaw_deg": 4})
    frame = render_frame(design, design.ids(), scene, wc)
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(wc.aruco_dictionary_id()))
    corners, ids, _ = det.detectMarkers(cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY))
    assert ids is not None and len(ids) >= 4
    T, K = frame.camera.T(), frame.camera.K()
    for quad, mid in zip(corners, ids.ravel(), strict=True):
        P = np.c_[wc.marker_corners(int(mid)), np.ones(4)] @ T.T
        uv = P[:, :3] @ K.T
        expected = uv[:, :2] / uv[:, 2:]
        assert np.abs(quad[0] - expected).max() < 2.0


def test_outdoor_scene_has_tarp_and_no_clutter(design):
    frame = render_frame(design, design.ids(), SceneSpec(seed=3, setting="outdoor"))
    assert frame.truth["setting"] == "outdoor"
    assert frame.truth["scene"]["clutter"] is False
    assert (frame.depth > 0).mean() > 0.8


def test_unknown_component_is_rejected(design):
    with pytest.raises(ValueError):
        render_frame(design, ["no_such_member"], SceneSpec())


def _footprint(prim) -> tuple:
    pts = prim.verts if prim.verts is not None else prim.center[None, :]
    return prim.material, tuple(np.round(pts[:, :2], 4).ravel())


def test_clutter_stays_put_while_the_side_stack_shrinks(design):
    from appliance.sim.render.clutter import scene_clutter

    workcell = load_workcell()
    ids = design.ids()
    first = scene_clutter(design, set(), workcell, 21, 0.0)
    later = scene_clutter(design, set(ids[: len(ids) // 2]), workcell, 21, 0.0)
    assert len(later[0]) < len(first[0])  # members went from the stack onto the table
    assert sorted(map(_footprint, later[1])) == sorted(map(_footprint, first[1]))
    other = scene_clutter(design, set(), workcell, 22, 0.0)
    assert sorted(map(_footprint, other[1])) != sorted(map(_footprint, first[1]))
