"""The loop's state estimate on rendered frames: the agents are asked only when perception's
evidence changed, and a lying VLM back-end shows as a fallback (then recovers)."""

from __future__ import annotations

import pytest

from appliance.agents.base import AgentChain, create_backend
from appliance.agents.scripted import ScriptedBackend
from appliance.agents.settings import GeometricSettings, ScriptedSettings
from appliance.config import AppConfig
from appliance.service.estimator import PipelineEstimator
from tests.fixtures.reference_frame import provisional_design


@pytest.fixture(scope="module")
def frames():
    from appliance.sim.render import render_frame
    from appliance.sim.scene import SceneSpec
    from appliance.workcell import load_workcell

    design = provisional_design()
    scene = SceneSpec(setting="indoor", clutter=False, people=0, seed=2)
    workcell = load_workcell()
    empty = render_frame(design, [], scene, workcell)
    plate = render_frame(design, ["bottom_plate"], scene, workcell)
    return design, empty, plate


def test_agents_run_only_when_evidence_changes_and_lying_vlm_falls_back(frames):
    design, empty, plate = frames
    liar = ScriptedBackend(ScriptedSettings(behaviour="wrong_ids"))
    chain = AgentChain([liar, create_backend(GeometricSettings())], invalid_retries=0)
    estimator = PipelineEstimator(design, AppConfig(), chain)
    first = estimator.estimate(empty)
    assert first.agents_asked and first.fallback and "invalid" in first.fallback
    assert first.backend == "geometric"
    again = estimator.estimate(empty)
    assert not again.agents_asked  # same evidence: the VLM is not asked on every frame
    calls = len(liar.calls)
    liar.behaviour = "good"  # the back-end answers properly again
    changed = estimator.estimate(plate)
    assert changed.agents_asked and changed.fallback is None and len(liar.calls) > calls
    assert changed.backend == "scripted"
