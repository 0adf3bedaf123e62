"""The `llama_cpp` back-end, for real, on the text-only gemma3-270m model from PyPI."""

from __future__ import annotations

import pytest

from appliance.agents.base import AgentChain
from appliance.agents.llama_cpp import LlamaCppBackend, library_status
from appliance.agents.models import ModelManifest
from appliance.agents.scripted import ScriptedBackend
from appliance.agents.settings import LlamaCppSettings
from tests.agents.helpers import inputs, tiny_design

pytestmark = pytest.mark.skipif(not library_status()[0], reason=library_status()[1])


@pytest.mark.slow
def test_gemma3_runs_in_process_and_its_reply_goes_through_validation():
    settings = LlamaCppSettings(model="gemma3-270m-q4-k-m", n_ctx=4096, max_tokens=24,
                                n_threads=2)
    llama = LlamaCppBackend(settings)
    assert llama.available() == (True, "") and not llama.vision
    chain = AgentChain([llama, ScriptedBackend()], invalid_retries=1)
    inp = inputs(tiny_design(), installed=["bottom_plate", "stud_1"], images=False)
    try:
        reply, name = chain.match(inp)
    finally:
        llama.close()
    # the model really ran, on the text form of the SCM and rectangles
    assert llama.stats["calls"] == chain.counters["llama_cpp.match.calls"] >= 1
    assert llama.stats["prompt_tokens"] >= 1500 * llama.stats["calls"]
    assert llama.stats["completion_tokens"] > 0
    assert llama.last_reply and llama.last_reply.lstrip().startswith("{")
    calls = chain.counters["llama_cpp.match.calls"]
    if chain.counters["llama_cpp.match.ok"]:
        assert name == "llama_cpp" and calls == 1 + chain.counters["llama_cpp.match.invalid"]
    else:  # a 270M model truncated at 24 tokens: rejected, retried once, then the fallback
        assert calls == 2 and chain.counters["llama_cpp.match.invalid"] == 2
        assert name == "scripted" and chain.counters["scripted.fallback_in"] == 1
        assert "invalid reply" in chain.last_errors["llama_cpp"]
    assert len(reply.component_matches) == len(inp.design.components)


def test_a_missing_model_makes_the_backend_unavailable_with_the_reason():
    llama = LlamaCppBackend(LlamaCppSettings(model="no-such-model"), manifest=ModelManifest())
    ok, why = llama.available()
    assert not ok and "unknown model 'no-such-model'" in why
