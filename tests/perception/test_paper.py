"""The paper's pipeline (fast=False) on a frame of the site simulator: side faces seen
obliquely, depth noise and misregistration, members as a crew lays them."""

import copy

import numpy as np
import pytest

from appliance.perception.paper_align import Realign, robust_shift, strip_offsets
from appliance.perception.pipeline import perceive
from appliance.perception.scoring import score_frame
from appliance.perception.settings import PerceptionSettings
from appliance.perception.surface import Surface
from appliance.sim.render import render_frame
from appliance.sim.scene import PlacementSpec, random_scene


@pytest.fixture(scope="module")
def site_frame(design):
    scene = random_scene(31337, "indoor").model_copy(
        update={"placement": PlacementSpec(crew=True), "reported_pose": "true"})
    frame = render_frame(design, [c.component_id for c in design.components], scene)
    assert frame.truth is not None
    frame.camera.T_camera_design = np.asarray(frame.truth["T_camera_design"]).tolist()
    return frame


def test_paper_pipeline_finds_the_members_where_the_crew_laid_them(design, site_frame):
    p = perceive(site_frame, design, PerceptionSettings(fast=False), profile="indoor")
    score, details = score_frame(design, p, site_frame.truth)
    assert score.recall >= 0.85 and score.precision >= 0.85, details
    assert p.timings_ms["paper_pipeline"] > 0


def test_depth_misregistered_by_two_pixels_is_realigned_from_the_strips(design, frame, installed):
    # the depth image 2 px right, 1 px down of the colour image (the pose comes from
    # colour): the design-edge estimate alone reads (1, 1) here; the strips tell the rest
    moved = copy.deepcopy(frame)
    moved.depth = np.zeros_like(frame.depth)
    moved.depth[1:, 2:] = frame.depth[:-1, :-2]
    p = perceive(moved, design, PerceptionSettings(fast=False), profile="indoor")
    truth = {"installed": sorted(installed), "visible": {"window_1_header_layer_1": 0.0}}
    score, details = score_frame(design, p, truth)
    assert score.recall >= 0.95 and score.precision >= 0.9, details


def test_strip_shift_is_the_common_part_of_the_boards_offsets():
    rng = np.random.default_rng(3)
    studs = [np.array([[x, 0], [x + 1.5, 0], [x + 1.5, 90], [x, 90]], float) for x in range(0, 200, 16)]
    plates = [np.array([[0, y], [200, y], [200, y + 1.5], [0, y + 1.5]], float) for y in (-1.5, 90, 91.5)]
    common = np.array([0.3, -0.2])
    rects = [p + common + rng.uniform(-0.15, 0.15, 2) for p in studs + plates]
    rects[0] = rects[0] + [0.45, 0]  # one board a crew laid well off its mark
    normals, offsets = strip_offsets(rects, studs + plates)
    assert len(offsets) >= len(rects) - 1  # a board 0.9 in off is beyond the reach
    shift, told = robust_shift(normals, offsets)
    assert np.allclose(shift, common, atol=0.08) and told.all()
    n2, o2 = strip_offsets(rects[:len(studs) + 2], studs + plates)  # two plates: y not told
    shift, told = robust_shift(n2, o2)
    assert shift[1] == 0.0 and told.tolist() == [True, False]


def test_realign_drops_the_surface_shift_on_an_axis_the_strips_cannot_tell(frame):
    seen = []

    def measure(depth_m):
        seen.append(depth_m)
        return Surface([0.0, 0.14], {}, {}, np.zeros(1), np.zeros(1, bool))

    surf = Surface([0.0, 0.14], {}, {}, np.zeros(1), np.zeros(1, bool), offset=(1, 2))
    depth = frame.depth_m()
    realign = Realign(depth, frame.camera.K(), frame.camera.T(), measure, (120.0, 48.0))
    again = realign(np.zeros(2), np.array([True, False]), surf)  # one plate: y not told
    assert again is not None and again.offset == (1, 0)
    assert np.array_equal(seen[0][:, :-1], depth[:, 1:])  # x keeps the surface's own shift
    assert realign(np.zeros(2), np.array([True, True]), surf) is None  # nothing to change
