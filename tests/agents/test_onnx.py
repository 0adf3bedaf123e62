"""The `onnx` back-end: the shipped learned Match model (models/match-mlp.onnx, checksummed in
the manifest) run by onnxruntime on a rendered frame, through the chain's validation; the
export reproduces the fitted network; a tampered file is never loaded."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from appliance.agents.base import AgentChain, AgentInputs
from appliance.agents.geometric import GeometricBackend
from appliance.agents.learned.backend import OnnxBackend
from appliance.agents.learned.features import N_FEATURES, member_features
from appliance.agents.models import ModelManifest
from appliance.agents.settings import OnnxSettings
from tests.fixtures.reference_frame import STUDS, provisional_design

ort = pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def scene():
    from appliance.perception.pipeline import perceive
    from appliance.perception.settings import PerceptionSettings
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import random_scene

    design = provisional_design()
    installed = {"bottom_plate", *STUDS[:5]}
    frame = render_frame(design, installed, random_scene(31, "indoor", clutter=True, people=1))
    frame.camera = frame.camera.model_copy(
        update={"T_camera_design": frame.truth["T_camera_design"]})
    return design, frame, perceive(frame, design, PerceptionSettings()), installed


def test_the_shipped_model_decides_a_rendered_frame_and_passes_the_chain(scene):
    design, frame, perception, installed = scene
    backend = OnnxBackend(OnnxSettings())
    assert backend.available() == (True, "")
    chain = AgentChain([backend])
    inputs = AgentInputs(design=design, perception=perception, frame=frame)
    reply, name = chain.match(inputs)
    assert name == "onnx" and backend.stats["calls"] == 1
    said = {m.component_id for m in reply.component_matches
            if m.match_status in ("matched_with_high_confidence", "partial_match")}
    wrong = len(said ^ installed)
    assert wrong <= 2, f"{wrong} of {len(design.components)} members wrong"
    assert chain.filter(inputs)[1] == "onnx"  # the geometric Filter, served by this back-end


def test_the_exported_graph_computes_what_was_fitted(tmp_path):
    pytest.importorskip("onnx")
    from appliance.agents.learned.train import export, fit

    rng = np.random.default_rng(5)
    x = rng.normal(size=(200, N_FEATURES)).astype(np.float32)
    y = (x[:, 0] + 0.5 * x[:, 3] > 0).astype(np.int64)
    mlp = fit(x, y, seed=3, epochs=200)
    path = export(mlp, tmp_path / "m.onnx")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (probs,) = session.run(None, {"features": x})
    assert np.allclose(probs, mlp.probabilities(x), atol=1e-5)
    assert ((probs[:, 1] >= 0.5) == (y == 1)).mean() > 0.95
    again = fit(x, y, seed=3, epochs=200)  # seeded: the same weights
    assert np.array_equal(again.w1, mlp.w1)


def test_a_tampered_model_file_is_never_loaded_and_geometric_answers(scene, tmp_path):
    design, frame, perception, _ = scene
    from appliance.agents.models import resolve_model

    good = resolve_model("match-mlp", suffixes=(".onnx",)).path
    bad = tmp_path / "match-mlp.onnx"
    bad.write_bytes(good.read_bytes()[:-4] + b"\0\0\0\0")
    manifest = ModelManifest.model_validate({"search_dirs": [str(tmp_path)], "models": {
        "match-mlp": {"file": "match-mlp.onnx",
                      "sha256": hashlib.sha256(good.read_bytes()).hexdigest()}}})
    backend = OnnxBackend(OnnxSettings(), manifest=manifest)
    ok, why = backend.available()
    chain = AgentChain([backend, GeometricBackend()])
    _, name = chain.match(AgentInputs(design=design, perception=perception, frame=frame))
    assert not ok and "sha256" in why
    assert name == "geometric" and "sha256" in chain.last_errors["onnx"]


def test_features_are_one_row_per_member(scene):
    design, frame, perception, _ = scene
    x = member_features(frame, design, perception)
    assert x.shape == (len(design.components), N_FEATURES) and np.isfinite(x).all()
