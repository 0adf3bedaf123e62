"""The `openai` back-end against the scripted chat-completions server on loopback (real HTTP)."""

from __future__ import annotations

import socket
import time

import pytest

from appliance.agents.base import AgentChain, BackendUnavailableError, InvalidReplyError
from appliance.agents.openai import OpenAIBackend
from appliance.agents.scripted import ScriptedBackend
from appliance.agents.settings import OpenAISettings
from appliance.agents.vlm_server import VLMServer
from tests.agents.helpers import inputs

INSTALLED = ["bottom_plate", "stud_1", "stud_2"]


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def server():
    srv = VLMServer(delay_s=3.0).start()
    yield srv
    srv.stop()


def backend(url: str, clock: Clock | None = None, sleeps: list[float] | None = None,
            **kw) -> OpenAIBackend:
    settings = OpenAISettings(base_url=url, model="scripted-vlm", **{
        "timeout_s": 2.0, "retries": 2, "backoff_s": 0.5, **kw})
    return OpenAIBackend(settings, clock=clock or Clock(),
                         sleep=(sleeps.append if sleeps is not None else lambda s: None))


def dead_url() -> str:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens here any more
    return f"http://127.0.0.1:{port}/v1"


def test_good_server_reply_passes_validation_and_requests_carry_schema_and_images(server):
    b = backend(server.base_url)
    chain = AgentChain([b])
    reply, name = chain.match(inputs(installed=INSTALLED, images=True))
    assert name == "openai"
    assert {m.component_id: m.matched_to for m in reply.component_matches}["stud_1"] == "P1"
    body = server.requests[0]
    assert body["model"] == "scripted-vlm"
    fmt = body["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["name"] == "match_reply"
    assert fmt["json_schema"]["schema"]["required"] == ["filtered_rectangles", "component_matches"]
    images = [p for p in body["messages"][1]["content"] if p["type"] == "image_url"]
    assert len(images) == 2
    assert all(p["image_url"]["url"].startswith("data:image/png;base64,") for p in images)
    kept, _ = chain.filter(inputs(installed=INSTALLED, images=True))
    assert kept.filtered_rectangles == ["P0", "P1", "P2"]
    assert b.breaker.state == "closed" and b.stats["requests"] == 2


def test_text_only_server_gets_scm_and_rectangles_as_text(server):
    b = backend(server.base_url, vision=False)
    AgentChain([b]).match(inputs(installed=INSTALLED))
    assert isinstance(server.requests[0]["messages"][1]["content"], str)


@pytest.mark.parametrize("behaviour", ["malformed_json", "wrong_ids", "schema_violation",
                                       "bad_envelope"])
def test_bad_replies_are_rejected_retried_once_then_the_next_backend_answers(server, behaviour):
    server.default = behaviour
    b = backend(server.base_url)
    chain = AgentChain([b, ScriptedBackend()])
    _, name = chain.match(inputs(installed=INSTALLED))
    assert name == "scripted"
    assert chain.counters["openai.match.invalid"] == 2
    assert len(server.requests) == 2
    assert b.breaker.state == "closed"  # the link works; the model misbehaves


def test_a_reply_slower_than_the_timeout_costs_one_timeout_and_falls_back(server):
    server.default = "slow"
    b = backend(server.base_url, timeout_s=0.3)
    chain = AgentChain([b, ScriptedBackend()])
    started = time.monotonic()
    _, name = chain.match(inputs())
    assert name == "scripted" and time.monotonic() - started < 2.0
    assert b.stats["timeouts"] == 1 and len(server.requests) == 1  # a timeout is not retried
    assert chain.counters["openai.match.unavailable"] == 1


def test_a_hung_server_opens_the_breaker_so_later_frames_cost_no_timeout(server):
    server.default = "hang"
    clock = Clock()
    b = backend(server.base_url, clock=clock, timeout_s=0.3, breaker_failures=2,
                breaker_reset_s=30)
    chain = AgentChain([b, ScriptedBackend()])
    for _ in range(2):
        assert chain.match(inputs())[1] == "scripted"
    started = time.monotonic()
    for _ in range(10):
        assert chain.match(inputs())[1] == "scripted"
    assert time.monotonic() - started < 0.5
    assert len(server.requests) == 2 and b.stats["timeouts"] == 2
    assert b.stats["breaker_rejected"] == 10
    ok, why = b.available()
    assert not ok and "breaker open" in why


def test_after_the_reset_time_one_probe_goes_out_and_a_good_reply_closes_the_breaker(server):
    server.queue.extend(["http_500"] * 3)
    clock = Clock()
    b = backend(server.base_url, clock=clock, breaker_failures=3, breaker_reset_s=30)
    chain = AgentChain([b, ScriptedBackend()])
    assert chain.match(inputs())[1] == "scripted"  # 3 attempts, all HTTP 500 -> open
    assert b.breaker.state == "open" and len(server.requests) == 3
    clock.t += 29
    assert chain.match(inputs())[1] == "scripted" and len(server.requests) == 3
    clock.t += 1
    assert chain.match(inputs())[1] == "openai"  # the half-open probe succeeds
    assert b.breaker.state == "closed" and len(server.requests) == 4


def test_nothing_listening_is_retried_with_exponential_backoff_then_unavailable():
    sleeps: list[float] = []
    b = backend(dead_url(), sleeps=sleeps, retries=3, backoff_s=0.25, breaker_failures=10)
    with pytest.raises(BackendUnavailableError, match="ConnectError"):
        b.match(inputs())
    assert sleeps == [0.25, 0.5, 1.0] and b.stats["link_errors"] == 4


def test_server_errors_are_retried_and_a_later_good_reply_is_used(server):
    server.queue.extend(["http_500"])
    sleeps: list[float] = []
    b = backend(server.base_url, sleeps=sleeps)
    reply, name = AgentChain([b]).filter(inputs(installed=INSTALLED))
    assert name == "openai" and sleeps == [0.5] and server.served == ["http_500", "good"]


def test_api_key_comes_from_a_file_and_is_sent_as_bearer(tmp_path):
    key = tmp_path / "vlm.key"
    key.write_text("sk-test-123\n")
    with VLMServer(api_key="sk-test-123") as srv:
        b = backend(srv.base_url, api_key_file=key)
        assert b.available() == (True, "")
        assert AgentChain([b]).filter(inputs())[1] == "openai"
        wrong = tmp_path / "wrong.key"
        wrong.write_text("sk-other")
        with pytest.raises(BackendUnavailableError, match="HTTP 401"):
            backend(srv.base_url, api_key_file=wrong).filter(inputs())


def test_a_missing_key_file_makes_the_backend_unavailable_with_the_reason(tmp_path, monkeypatch):
    b = backend("http://127.0.0.1:9/v1", api_key_file=tmp_path / "absent.key")
    ok, why = b.available()
    assert not ok and "absent.key" in why
    monkeypatch.setenv("CREDENTIALS_DIRECTORY", str(tmp_path))
    (tmp_path / "cred.key").write_text("sk-x")
    from pathlib import Path
    assert backend("http://127.0.0.1:9/v1", api_key_file=Path("cred.key")).available()[0]


def test_non_chat_completion_body_is_an_invalid_reply(server):
    server.default = "bad_envelope"
    with pytest.raises(InvalidReplyError, match="not a chat-completion"):
        backend(server.base_url).filter(inputs())


def test_a_prompt_that_cannot_be_built_does_not_use_up_the_half_open_probe(server):
    from appliance.agents.base import AgentInputs

    clock = Clock()
    b = backend(server.base_url, clock=clock, breaker_failures=1, breaker_reset_s=5)
    b.breaker.record_failure()
    clock.t += 5
    good = inputs()
    no_frame = AgentInputs(design=good.design, perception=good.perception, frame=None)
    with pytest.raises(BackendUnavailableError, match="RGB frame"):
        b.filter(no_frame)  # vision prompt needs the frame; nothing was sent
    assert b.filter(good) and b.breaker.state == "closed" and len(server.requests) == 1
