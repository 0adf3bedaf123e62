"""The `openai` back-end against llama.cpp's own OpenAI-compatible server (llama-cpp-python's
`llama_cpp.server`) run as a real process on loopback, serving a local GGUF (the tiny
random-weight text model of tests/agents/tinyvlm.py, so each call takes milliseconds): good
replies, a stopped server (timeouts, the breaker, the probe after it), a server killed mid-call,
and the chain local -> remote -> geometric falling back cleanly each time."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time

import httpx
import pytest

from appliance.agents.base import AgentChain
from appliance.agents.geometric import GeometricBackend
from appliance.agents.llama_cpp import LlamaCppBackend, library_status
from appliance.agents.models import ModelManifest
from appliance.agents.openai import OpenAIBackend
from appliance.agents.settings import GeometricSettings, LlamaCppSettings, OpenAISettings
from tests.agents.helpers import inputs, tiny_design

pytestmark = pytest.mark.skipif(not library_status()[0], reason=library_status()[1])
pytest.importorskip("gguf")
pytest.importorskip("uvicorn", reason="llama-cpp-python[server] is not installed")

from tests.agents.tinyvlm import write_text_model  # noqa: E402

INSTALLED = ["bottom_plate", "stud_1"]


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """`python -m llama_cpp.server` serving one model on 127.0.0.1 (one thread)."""

    def __init__(self, model, log) -> None:
        self.port = _port()
        self.base_url = f"http://127.0.0.1:{self.port}/v1"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "llama_cpp.server", "--model", str(model), "--host",
             "127.0.0.1", "--port", str(self.port), "--n_ctx", "12288", "--n_threads", "1",
             "--model_alias", "tiny"], stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait for it to answer, or for it to die
            if self.proc.poll() is not None:
                raise RuntimeError(f"llama_cpp.server exited {self.proc.returncode}")
            try:
                if httpx.get(f"{self.base_url}/models", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                time.sleep(0.1)
        raise RuntimeError("llama_cpp.server did not start within 60 s")

    def waiting_request(self) -> bool:
        """True when a connection to the server holds request bytes it has not read yet."""
        port = f"{self.port:04X}"
        with open("/proc/net/tcp") as f:
            for line in f.readlines()[1:]:
                local, state, queues = line.split()[1], line.split()[3], line.split()[4]
                if local.endswith(":" + port) and state == "01" and int(queues.split(":")[1], 16):
                    return True
        return False

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.kill()
        self.proc.wait(10)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    return write_text_model(tmp_path_factory.mktemp("served") / "tiny-text.gguf")


@pytest.fixture(scope="module")
def server(model, tmp_path_factory):
    """One server for the tests that leave it running (a stopped one is continued)."""
    with open(tmp_path_factory.mktemp("log") / "server.log", "wb") as log:
        srv = Server(model, log)
        yield srv
        srv.stop()


@pytest.fixture
def doomed(model, tmp_path):
    """A server of its own for the test that kills it."""
    with open(tmp_path / "server.log", "wb") as log:
        srv = Server(model, log)
        yield srv
        srv.stop()


def remote(url: str, clock: Clock | None = None, **kw) -> OpenAIBackend:
    settings = OpenAISettings(**{"base_url": url, "model": "tiny", "vision": False,
                                 "response_format": "json_object", "max_tokens": 400,
                                 "timeout_s": 20, "retries": 1, "backoff_s": 0.01, **kw})
    return OpenAIBackend(settings, clock=clock or Clock(), sleep=lambda s: None)


def local_missing() -> LlamaCppBackend:
    """The box's local back-end with its model not (yet) on the box: unavailable."""
    return LlamaCppBackend(LlamaCppSettings(model="site-vlm"), manifest=ModelManifest())


def test_llama_cpp_server_answers_the_filter_through_the_chain(server):
    b = remote(server.base_url)
    chain = AgentChain([local_missing(), b, GeometricBackend(GeometricSettings())])
    reply, name = chain.filter(inputs(tiny_design(), installed=INSTALLED, images=False))
    assert name == "openai" and set(reply.filtered_rectangles) <= {"P0", "P1"}
    assert chain.counters["llama_cpp.filter.unavailable"] == 1
    assert b.stats["requests"] == 1 and b.stats["completion_tokens"] > 0
    assert b.stats["prompt_tokens"] > 1000  # the filter prompt really went to the model


def test_openais_json_schema_form_fails_on_llama_cpp_server_so_it_needs_json_object(server):
    b = remote(server.base_url, response_format="json_schema")
    chain = AgentChain([b, GeometricBackend(GeometricSettings())])
    _, name = chain.filter(inputs(tiny_design(), installed=INSTALLED, images=False))
    # llama_cpp.server answers OpenAI's json_schema response format with HTTP 500
    assert name == "geometric" and "HTTP 500" in chain.last_errors["openai"]
    assert b.stats["server_errors"] == 2  # retried once, as any server error


def test_a_stopped_server_times_out_opens_the_breaker_and_the_probe_closes_it(server):
    clock = Clock()
    b = remote(server.base_url, clock, timeout_s=3, breaker_failures=2, breaker_reset_s=30)
    chain = AgentChain([b, GeometricBackend(GeometricSettings())])
    inp = inputs(tiny_design(), installed=INSTALLED, images=False)
    server.proc.send_signal(signal.SIGSTOP)  # hung: accepts connections, never answers
    try:
        for _ in range(3):
            assert chain.filter(inp)[1] == "geometric"
        assert b.stats["timeouts"] == 2 and b.stats["breaker_rejected"] == 1
        assert b.breaker.state == "open"
    finally:
        server.proc.send_signal(signal.SIGCONT)
    clock.t += 30
    assert chain.filter(inp)[1] == "openai" and b.breaker.state == "closed"


def test_a_server_killed_mid_call_falls_back_to_geometric_and_later_frames_cost_nothing(doomed):
    server = doomed
    clock = Clock()
    b = remote(server.base_url, clock, retries=2, breaker_failures=3, breaker_reset_s=60)
    chain = AgentChain([local_missing(), b, GeometricBackend(GeometricSettings())])
    inp = inputs(tiny_design(), installed=INSTALLED, images=False)
    assert chain.filter(inp)[1] == "openai"
    server.proc.send_signal(signal.SIGSTOP)  # hold the next request in flight
    result: dict[str, object] = {}
    call = threading.Thread(target=lambda: result.update(zip(("reply", "name"),
                                                             chain.match(inp), strict=True)))
    call.start()
    deadline = time.monotonic() + 20
    while not server.waiting_request():  # the request has reached the server's socket
        assert time.monotonic() < deadline, "the request never reached the server"
        time.sleep(0.01)
    os.kill(server.proc.pid, signal.SIGKILL)  # killed mid-call
    server.proc.wait(10)
    call.join(30)
    assert not call.is_alive() and result["name"] == "geometric"
    assert b.stats["link_errors"] == 3 and b.breaker.state == "open"
    assert "unavailable" in chain.last_errors["openai"]
    requests = b.stats["requests"]
    for _ in range(5):  # the dead server costs no more connections until the reset time
        assert chain.match(inp)[1] == "geometric"
    assert b.stats["requests"] == requests and b.stats["breaker_rejected"] == 5
