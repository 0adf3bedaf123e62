"""The paper's pipeline (fast=False) on a frame of the site simulator: side faces seen
obliquely, depth noise and misregistration, members as a crew lays them."""

import numpy as np
import pytest

from appliance.perception.pipeline import perceive
from appliance.perception.scoring import score_frame
from appliance.perception.settings import PerceptionSettings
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
