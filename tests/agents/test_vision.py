"""The vision path executed: a tiny random-weight model + projector (tests/agents/tinyvlm.py)
loaded by the box's own `llama_cpp` back-end, the design image and the frame sent through
llama.cpp's multimodal handler, a grammar-constrained reply validated by the chain's schemas.
Random weights prove the path, not accuracy (benchmarks/vision_path.py reports the timings)."""

from __future__ import annotations

import hashlib

import pytest

from appliance.agents.base import AgentChain, InvalidReplyError, _as_model, validate_match
from appliance.agents.llama_cpp import LlamaCppBackend, library_status
from appliance.agents.models import ModelManifest
from appliance.agents.prompting import filter_messages, filter_schema
from appliance.agents.schemas import FilterReply, MatchReply
from appliance.agents.settings import LlamaCppSettings
from tests.agents.helpers import inputs, tiny_design

pytestmark = pytest.mark.skipif(not library_status()[0], reason=library_status()[1])
gguf = pytest.importorskip("gguf")

from tests.agents.tinyvlm import TinyVLM, write_pair  # noqa: E402


def _entry(path, **kw) -> dict:
    return {"file": path.name, "sha256": hashlib.sha256(path.read_bytes()).hexdigest(), **kw}


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tinyvlm")
    model, proj = write_pair(folder)
    manifest = ModelManifest.model_validate({"search_dirs": [str(folder)], "models": {
        "tiny-vlm": _entry(model, mmproj="tiny-vlm-mmproj"), "tiny-vlm-mmproj": _entry(proj)}})
    return manifest, model, proj


@pytest.fixture(scope="module")
def vlm(pair):
    backend = LlamaCppBackend(LlamaCppSettings(model="tiny-vlm", n_ctx=16384, n_threads=1,
                                               max_tokens=2400), manifest=pair[0])
    yield backend
    backend.close()


def test_the_pair_is_small_and_resolves_as_a_vision_model(pair, vlm):
    _, model, proj = pair
    assert model.stat().st_size + proj.stat().st_size < 4_000_000  # a few MB
    assert vlm.available() == (True, "") and vlm.vision and vlm.resolve().mmproj == proj


def test_filter_sends_both_images_and_the_constrained_reply_passes_the_chain(vlm):
    inp = inputs(tiny_design(), installed=["bottom_plate", "stud_1"], images=False)
    chain = AgentChain([vlm], invalid_retries=0)
    reply, name = chain.filter(inp)  # perception image and scene photo, rendered by the box
    assert name == "llama_cpp" and isinstance(reply, FilterReply)
    assert set(reply.filtered_rectangles) <= {"P0", "P1"}
    assert vlm.stats["completion_tokens"] > 0 and vlm.stats["truncated"] == 0
    # the two images went through the projector into the prompt: 256 tokens each
    with_images = vlm.stats["prompt_tokens"]
    messages = filter_messages(inp, vision=True)
    messages[1]["content"] = [p for p in messages[1]["content"] if p["type"] == "text"]
    vlm.complete(messages, filter_schema(inp))
    text = vlm.stats["prompt_tokens"] - with_images
    assert abs(with_images - text - 2 * TinyVLM().image_tokens) <= 2


def test_base_match_sends_design_image_and_frame_and_the_reply_fits_the_schema(vlm):
    inp = inputs(tiny_design(), installed=["bottom_plate"], images=False, mode="base")
    raw = vlm.match(inp)  # design image (rendered by the box) + the raw RGB frame
    assert vlm.stats["truncated"] == 0
    reply = _as_model(raw, MatchReply)  # the grammar kept it inside the schema
    assert len(reply.component_matches) == len(inp.design.components)  # minItems = maxItems
    assert {m.component_id for m in reply.component_matches} <= set(inp.design.ids())
    try:  # random weights: the semantic checks may reject it, but only for what it says
        validate_match(raw, inp)
    except InvalidReplyError as exc:
        assert "schema violation" not in str(exc) and "not JSON" not in str(exc)


def test_a_projector_that_is_not_a_clip_file_makes_the_load_fail_cleanly(pair, tmp_path):
    manifest, model, _ = pair
    bad = tmp_path / "tiny-vlm-mmproj.gguf"
    bad.write_bytes(model.read_bytes())  # a text model where the projector should be
    broken = ModelManifest.model_validate({"search_dirs": [str(tmp_path), *manifest.search_dirs],
                                           "models": {**{k: v.model_dump() for k, v in
                                                         manifest.models.items()},
                                                      "tiny-vlm-mmproj": _entry(bad)}})
    backend = LlamaCppBackend(LlamaCppSettings(model="tiny-vlm", n_ctx=4096, n_threads=1),
                              manifest=broken)
    from appliance.agents.scripted import ScriptedBackend

    chain = AgentChain([backend, ScriptedBackend()])
    _, name = chain.filter(inputs(tiny_design(), images=False))
    assert name == "scripted" and "unavailable" in chain.last_errors["llama_cpp"]
    backend.close()
