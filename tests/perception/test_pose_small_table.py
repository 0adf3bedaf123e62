"""A small table in a large view: the pose check looks for the table plane where the pose
puts the table, not at the dominant depth plane of the image (the floor around a small
table, 0.6-1.0 m lower, is not the table), so a correct pose is not refused and a wrong
one still is."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.design.authoring import DrawingStyle, write_drawing
from appliance.design.importer import import_design
from appliance.design.walls import Opening, WallSpec, build_wall
from appliance.perception.pose import PoseRefusedError, PoseSolver
from appliance.sim.render import render_frame
from appliance.sim.scene import CameraSpec, MarkerCover, PlacementSpec, PoseError, SceneSpec
from appliance.workcell import Marker, Table, load_workcell

ALL_COVERED = [MarkerCover(marker_id=i, share=1.0, kind="rag") for i in range(4)]


@pytest.fixture(scope="module")
def small_wall(tmp_path_factory):
    """An 8 ft wall with a window: about 30 % of the view at 3.8 m."""
    spec = WallSpec(length=96, height=97.125, spacing=16,
                    openings=[Opening(30, 66, 36, 72, header_depth=7.25)])
    path = write_drawing(build_wall(spec), tmp_path_factory.mktemp("w") / "w.dxf", DrawingStyle())
    return import_design(path)


def small_table(design, floor_m: float):  # noqa: ANN001, ANN201
    """A table just larger than the wall, its markers at the corners, the floor this far below."""
    x0, y0, x1, y1 = (v * 0.0254 for v in design.extent())
    wc = load_workcell()
    return wc.model_copy(update={
        "table": Table(x_range=(x0 - 0.35, x1 + 0.35), y_range=(y0 - 0.35, y1 + 0.35),
                       height_m=floor_m),
        "markers": [Marker(id=i, center=c) for i, c in enumerate(
            [(x0 - 0.2, y0 - 0.2), (x1 + 0.2, y0 - 0.2), (x1 + 0.2, y1 + 0.2),
             (x0 - 0.2, y1 + 0.2)])]})


CASES = [  # (seed, floor below the table top m, camera offset m, setting)
    (1, 0.8, (0.0, 0.0), "indoor"), (2, 0.6, (1.6, 0.3), "indoor"),
    (3, 1.0, (-1.5, -0.4), "outdoor"), (4, 0.8, (1.9, 0.0), "indoor"),
    (5, 0.9, (0.4, -0.9), "outdoor"),
]


@pytest.mark.parametrize(("seed", "floor_m", "offset", "setting"), CASES)
def test_the_true_pose_over_a_small_table_is_not_refused(small_wall, seed, floor_m, offset,
                                                          setting):
    wc = small_table(small_wall, floor_m)
    scene = SceneSpec(seed=seed, setting=setting, covers=ALL_COVERED, reported_pose="true",
                      camera=CameraSpec(height_m=3.8, offset=offset, tilt_deg=1.0),
                      placement=PlacementSpec(crew=True))
    ids = small_wall.ids()
    frame = render_frame(small_wall, ids[: len(ids) * 2 // 3], scene, wc)
    decision = PoseSolver(wc, design=small_wall).solve(frame, "camera.json")
    assert decision.source == "camera.json"
    assert decision.check is not None and decision.check.verdict == "ok", decision.reason


def test_a_wrong_pose_over_a_small_table_is_still_refused_or_flagged(small_wall):
    wc = small_table(small_wall, 0.8)
    scene = SceneSpec(seed=9, covers=ALL_COVERED, reported_pose="error",
                      pose_error=PoseError(shift_m=(0.0, 0.0, 0.25), rotation_deg=(1.5, 0.0, 0.0)),
                      camera=CameraSpec(height_m=3.8, offset=(1.2, 0.2)))
    frame = render_frame(small_wall, small_wall.ids(), scene, wc)
    true = np.asarray(frame.truth["T_camera_design"])
    assert np.abs(frame.camera.T() - true).max() > 0.05
    try:
        decision = PoseSolver(wc, design=small_wall).solve(frame, "camera.json")
    except PoseRefusedError:
        return
    assert not decision.reliable and decision.check is not None
    assert decision.check.verdict != "ok", decision.reason
