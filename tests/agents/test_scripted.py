"""The scripted VLM and the chain: every reply validated, retried once, then the next back-end."""

from __future__ import annotations

import json

import pytest

from appliance.agents.base import AgentChain, AgentError, BackendUnavailableError, create_backend
from appliance.agents.schemas import MatchReply
from appliance.agents.scripted import BEHAVIOURS, ScriptedBackend, behaviour_reply
from appliance.agents.settings import AgentsSettings, ScriptedSettings
from tests.agents.helpers import inputs

INSTALLED = ["bottom_plate", "stud_1", "stud_2"]


def test_good_behaviour_matches_the_rectangles_lying_on_member_footprints():
    inp = inputs(installed=INSTALLED, extra=[(200, 200, 210, 201.5)])  # P3: a stray board
    reply, name = AgentChain([ScriptedBackend()]).match(inp)
    by_id = {m.component_id: m for m in reply.component_matches}
    assert name == "scripted"
    assert by_id["stud_2"].matched_to == "P2" and by_id["stud_2"].design_rectangle_id == "rect_002"
    assert by_id["top_plate_layer_1"].match_status == "not_matched"
    assert reply.filtered_rectangles == ["P3"]
    kept, _ = AgentChain([ScriptedBackend()]).filter(inp)
    assert kept.filtered_rectangles == ["P0", "P1", "P2"]


def test_oracle_behaviour_follows_the_frames_truth_even_without_rectangles():
    inp = inputs(installed=["bottom_plate"])
    inp.frame.truth = {"installed": ["bottom_plate", "stud_1"]}
    backend = ScriptedBackend(ScriptedSettings(behaviour="oracle"))
    reply, _ = AgentChain([backend]).match(inp)
    by_id = {m.component_id: m for m in reply.component_matches}
    assert by_id["bottom_plate"].matched_to == "P0"
    assert by_id["stud_1"].match_status == "inferred_installed"
    assert by_id["stud_2"].match_status == "not_matched"
    inp.frame.truth = None
    with pytest.raises(BackendUnavailableError, match="truth"):
        backend.match(inp)


@pytest.mark.parametrize("behaviour", ["malformed_json", "wrong_ids", "schema_violation"])
@pytest.mark.parametrize("kind", ["match", "filter"])
def test_every_faulty_behaviour_is_caught_by_validation_and_falls_back(behaviour, kind):
    bad = ScriptedBackend(ScriptedSettings(behaviour=behaviour), name="bad")
    chain = AgentChain([bad, ScriptedBackend()])
    reply, name = getattr(chain, kind)(inputs(installed=INSTALLED))
    assert name == "scripted"
    assert chain.counters[f"bad.{kind}.invalid"] == 2  # tried, retried once
    assert chain.counters["scripted.fallback_in"] == 1
    assert chain.counters[f"scripted.{kind}.ok"] == 1


def test_an_invalid_reply_is_retried_once_and_the_retry_is_used():
    good = json.loads(behaviour_reply("match", "good", inputs()))
    backend = ScriptedBackend(match=["not json at all", good])
    chain = AgentChain([backend])
    reply, _ = chain.match(inputs())
    assert isinstance(reply, MatchReply) and backend.calls == ["match", "match"]
    assert chain.counters["scripted.match.invalid"] == 1
    assert chain.counters["scripted.match.ok"] == 1
    assert "invalid reply" not in chain.last_errors.get("scripted", "")


def test_queued_exceptions_and_functions_are_served_in_order():
    backend = ScriptedBackend(filter=[BackendUnavailableError("link down"),
                                      lambda inp: {"filtered_rectangles": ["P0"]}])
    chain = AgentChain([backend, ScriptedBackend(name="spare")])
    _, name = chain.filter(inputs())
    assert name == "spare" and chain.counters["scripted.filter.unavailable"] == 1
    reply, name = chain.filter(inputs())
    assert name == "scripted" and reply.filtered_rectangles == ["P0"]


def test_when_every_backend_fails_the_chain_says_why():
    chain = AgentChain([ScriptedBackend(ScriptedSettings(behaviour="unavailable"))])
    with pytest.raises(AgentError, match="unavailable"):
        chain.match(inputs())


def test_scripted_backend_is_chosen_by_name_in_configuration():
    settings = AgentsSettings.model_validate({"chain": [{"type": "scripted",
                                                         "behaviour": "wrong_ids"}]})
    backend = create_backend(settings.chain[0])
    assert isinstance(backend, ScriptedBackend) and backend.behaviour == "wrong_ids"
    assert set(BEHAVIOURS) >= {"good", "oracle"}


@pytest.mark.parametrize("change", [
    {"match_status": "not_matched", "matched_to": "P0"},
    {"match_status": "inferred_installed", "matched_to": "P0",
     "inference_type": "dependency_inference"},
    {"match_status": "inferred_installed", "matched_to": None, "inference_type": None},
    {"match_status": "partial_match", "inference_type": "multi_layer_inference"},
])
def test_replies_contradicting_appendix_a_output_rules_are_invalid(change):
    reply = json.loads(behaviour_reply("match", "good", inputs()))
    reply["component_matches"][0].update(change)
    chain = AgentChain([ScriptedBackend(match=[reply, reply]), ScriptedBackend(name="spare")])
    assert chain.match(inputs())[1] == "spare"
    assert chain.counters["scripted.match.invalid"] == 2
