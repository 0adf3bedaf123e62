"""Auto profile (indoor/outdoor from the frame) and what the outdoor profile changes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from appliance.perception.geometry import INCH
from appliance.perception.profile import CUES, classify, detect_profile, profile_cues
from appliance.perception.settings import AutoProfileSettings, PerceptionSettings
from appliance.perception.surface import smoothed_height


@pytest.fixture(scope="module")
def reference():
    from appliance.design.importer import import_design

    return import_design("configs/designs/reference-frame.dxf")


@pytest.fixture(scope="module")
def rendered(reference):
    """One indoor and one outdoor frame from the real renderer (seeds outside the fit's)."""
    from appliance.sim.render import render_frame
    from appliance.sim.scene import LightSpec, random_scene

    ids = reference.ids()[:12]
    out = {}
    for setting, seed, exposure in (("indoor", 901, 1.5), ("outdoor", 902, 0.7)):
        scene = random_scene(seed, setting, clutter=True, people=1)
        scene.light = LightSpec(exposure=exposure)  # bright indoors, dark outdoors
        out[setting] = render_frame(reference, ids, scene)
    return out


def test_default_classifier_tells_rendered_indoor_from_outdoor_across_exposure(rendered):
    for setting, frame in rendered.items():
        d = detect_profile(frame)
        assert d.profile == setting
        assert d.sure
        assert (d.p_outdoor > 0.5) == (setting == "outdoor")


def test_cues_reflect_the_physics_of_each_setting(rendered):
    i, o = profile_cues(rendered["indoor"]), profile_cues(rendered["outdoor"])
    assert set(i) == set(CUES)
    assert o["band"] > 1.3 * i["band"]  # wider stereo baseline, wider left band
    assert i["drop_m"] > o["drop_m"] + 0.2  # shop floor far below, ground close under trestles
    assert o["ground_match"] < i["ground_match"]  # one tarp under and around the frame


def test_unsure_decision_falls_back_to_the_configured_safer_profile():
    s = AutoProfileSettings(cues=["band"], mean=[0.0], scale=[1.0], weights=[1.0], bias=0.0,
                            margin=0.3, unsure="indoor")
    near = classify({"band": 0.2}, s)  # P ~ 0.55
    assert not near.sure and near.profile == "indoor"
    far = classify({"band": 3.0}, s)
    assert far.sure and far.profile == "outdoor"
    low = classify({"band": -3.0}, s.model_copy(update={"unsure": "outdoor"}))
    assert low.sure and low.profile == "indoor"


def test_unmeasurable_cue_counts_as_average_not_as_zero():
    s = AutoProfileSettings(cues=["band", "drop_m"], mean=[0.0, 0.5], scale=[1.0, 0.1],
                            weights=[0.0, -5.0], bias=0.0)
    assert classify({"band": 0.0, "drop_m": math.nan}, s).p_outdoor == pytest.approx(0.5)
    assert classify({"band": 0.0, "drop_m": 0.0}, s).p_outdoor > 0.99


def test_perception_reports_auto_profile_and_its_probability(rendered, reference):
    from appliance.perception.pipeline import perceive

    p = perceive(rendered["outdoor"], reference)
    assert p.profile == "outdoor"
    extra = p.model_dump()["profile_auto"]
    assert extra["sure"] and extra["p_outdoor"] > 0.8
    assert perceive(rendered["outdoor"], reference, profile="indoor").model_dump()["profile_auto"] is None


def test_outdoor_profile_masks_depth_inconsistent_with_its_neighbourhood():
    K = np.array([[100.0, 0, 32], [0, 100.0, 32], [0, 0, 1]])
    T = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2.0], [0, 0, 0, 1]], float)
    depth = np.full((64, 64), 2.0, np.float32)
    depth[20, 20] = 1.7  # a 30 cm spike: a speckle
    rng = np.random.default_rng(0)
    sparse = rng.random((16, 16)) < 0.7  # glare speckle: most pixels without depth
    sparse[8, 8] = False
    depth[40:56, 40:56][sparse] = 0.0
    w = PerceptionSettings().weights("outdoor")
    indoor = smoothed_height(depth, K, T)
    outdoor = smoothed_height(depth, K, T, w.depth_consistency_in * INCH, w.depth_min_support)
    assert np.isfinite(indoor[20, 20]) and np.isnan(outdoor[20, 20])
    assert np.isfinite(indoor[48, 48]) and np.isnan(outdoor[48, 48])  # a lone pixel in speckle
    assert np.isfinite(outdoor[10, 10]) and abs(outdoor[10, 10]) < 1e-3  # the plain table stays
    assert np.isfinite(outdoor[20, 22])  # beside the spike: the median ignores it
