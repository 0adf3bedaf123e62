"""A local model is verified and loaded in the background: the chain falls back meanwhile and
/health shows the phase; a bad checksum leaves it unavailable, never loaded."""

from __future__ import annotations

import time

import pytest

from appliance.agents.base import BackendUnavailableError
from appliance.agents.llama_cpp import LlamaCppBackend, library_status
from appliance.agents.settings import LlamaCppSettings
from appliance.service.preload import Preloading
from tests.agents.helpers import inputs, tiny_design


def _until(condition, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


@pytest.mark.skipif(not library_status()[0], reason=library_status()[1])
def test_the_model_loads_in_the_background_and_is_used_once_loaded():
    started = time.monotonic()
    backend = Preloading(LlamaCppBackend(LlamaCppSettings(
        model="gemma3-270m-q4-k-m", n_ctx=4096, max_tokens=16, n_threads=2)))
    try:
        assert time.monotonic() - started < 0.5  # the caller (the service start) never waits
        if not backend.ready:
            with pytest.raises(BackendUnavailableError, match="llama_cpp: (waiting|verifying|loading)"):
                backend.match(inputs(tiny_design(), installed=[], images=False))
        _until(lambda: backend.ready)
        assert backend.detail().startswith("ready after") and backend.available() == (True, "")
        assert backend.inner._llm is not None  # loaded (inference: tests/agents/test_llama_cpp)
    finally:
        backend.close()


def test_a_model_failing_its_checksum_stays_unavailable_with_the_reason(tmp_path):
    model = tmp_path / "bad.gguf"
    model.write_bytes(b"GGUF" + bytes(1000))
    (tmp_path / "bad.gguf.sha256").write_text("0" * 64 + "  bad.gguf\n")
    backend = Preloading(LlamaCppBackend(LlamaCppSettings(model=str(model))))
    try:
        _until(lambda: backend.phase.startswith("unavailable"), 20)
        assert "sha256" in backend.detail() and not backend.ready
        with pytest.raises(BackendUnavailableError, match="sha256"):
            backend.filter(inputs(tiny_design(), installed=[], images=False))
    finally:
        backend.close()
