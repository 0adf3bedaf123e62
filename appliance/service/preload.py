"""A local model's checksum and load run in the background, never on the loop thread.

:class:`Preloading` wraps a back-end that has a ``load()`` (the llama.cpp one): until the
model is verified and loaded its calls raise BackendUnavailableError with the progress, so
the agent chain answers with the next back-end meanwhile and /health shows the phase.
"""

from __future__ import annotations

import time
from typing import Any

from appliance.agents.base import AgentBackend, AgentInputs, BackendUnavailableError
from appliance.service.parts import Retrying


class Preloading(AgentBackend):
    """Another back-end, usable once its background load has finished."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name  # type: ignore[misc]  # the chain counts by the real name
        self.phase = "waiting"
        self.started = time.monotonic()
        self.part: Retrying[Any] = Retrying(f"model ({inner.name})", self._load, first_wait_s=0.0,
                                            initial_s=30.0, max_s=600.0)

    def _load(self) -> Any:
        self.phase = "verifying the model checksum"
        ok, why = self.inner.available()  # resolves the files and checks their sha256
        if not ok:
            self.phase = f"unavailable: {why}"
            raise BackendUnavailableError(why)
        self.phase = "loading the model"
        self.inner.load()
        self.phase = f"ready after {time.monotonic() - self.started:.1f} s"
        return self.inner

    @property
    def ready(self) -> bool:
        """Whether the model is loaded."""
        return self.part.ready

    def detail(self) -> str:
        """The loading progress for /health."""
        if self.ready:
            return self.phase
        return f"{self.name}: {self.phase} ({time.monotonic() - self.started:.0f} s)"

    def available(self) -> tuple[bool, str]:
        """Available once loaded."""
        return (True, "") if self.ready else (False, self.detail())

    def _get(self) -> Any:
        if not self.ready:
            raise BackendUnavailableError(self.detail())
        return self.inner

    def match(self, inputs: AgentInputs) -> Any:
        """The loaded back-end's Match reply."""
        return self._get().match(inputs)

    def filter(self, inputs: AgentInputs) -> Any:
        """The loaded back-end's Filter reply."""
        return self._get().filter(inputs)

    def close(self) -> None:
        """Stop loading; free the model."""
        self.part.stop()
        self.inner.close()
