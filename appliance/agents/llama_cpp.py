"""The `llama_cpp` back-end: a local quantised model run in-process by llama-cpp-python.

Model and projector paths and checksums come from models/manifest.yaml. With a vision
projector (`mmproj`) the images are passed through llama.cpp's multimodal chat handler;
without one the model is run text-only (the SCM and rectangles as JSON text). The output is
constrained by a grammar built from the reply's JSON schema, and still validated by the
chain. The library is imported only when the back-end is used, so a missing build makes
`available()` false with the reason instead of breaking the appliance.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from typing import Any

from appliance.agents.base import AgentBackend, AgentInputs, BackendUnavailableError
from appliance.agents.models import ModelFileError, ModelManifest, ResolvedModel, resolve_model
from appliance.agents.prompting import filter_messages, filter_schema, match_messages, match_schema
from appliance.agents.settings import LlamaCppSettings

log = logging.getLogger(__name__)


def library_status() -> tuple[bool, str]:
    """Whether llama-cpp-python can be imported here, and if not, why."""
    try:
        import llama_cpp  # noqa: F401
    except ImportError as exc:
        return False, f"llama-cpp-python is not installed ({exc}); pip install 'framewright[llm]'"
    except OSError as exc:  # the shared library exists but cannot be loaded
        return False, f"llama-cpp-python cannot load its library: {exc}"
    return True, ""


class LlamaCppBackend(AgentBackend):
    """Match and Filter agents answered by a GGUF model loaded in this process."""

    name = "llama_cpp"

    def __init__(self, settings: LlamaCppSettings, *, manifest: ModelManifest | None = None) -> None:
        self.settings = settings
        self._manifest = manifest
        self._resolved: ResolvedModel | None = None
        self._llm: Any = None
        self._lock = threading.Lock()  # one llama context is not safe to share across threads
        self.stats: Counter[str] = Counter()
        self.last_reply: str | None = None
        self.last_infer_ms = 0

    def resolve(self) -> ResolvedModel:
        """The verified model (and projector) files; cached after the first success."""
        if self._resolved is None:
            self._resolved = resolve_model(self.settings.model, self._manifest,
                                           mmproj=self.settings.mmproj)
        return self._resolved

    @property
    def vision(self) -> bool:
        """True when the model has a vision projector (images are sent)."""
        return self.resolve().mmproj is not None

    def available(self) -> tuple[bool, str]:
        """False when the library is missing or the model is missing or fails its checksum."""
        ok, why = library_status()
        if not ok:
            return ok, why
        try:
            self.resolve()
        except ModelFileError as exc:
            return False, str(exc)
        return True, ""

    def _load(self) -> Any:
        if self._llm is not None:
            return self._llm
        ok, why = library_status()
        if not ok:
            raise BackendUnavailableError(why)
        from llama_cpp import Llama

        model = self.resolve()
        handler = None
        if model.mmproj is not None:
            from llama_cpp.llama_chat_format import MTMDChatHandler

            handler = MTMDChatHandler(clip_model_path=str(model.mmproj), verbose=False)
        started = time.monotonic()
        try:
            self._llm = Llama(model_path=str(model.path), n_ctx=self.settings.n_ctx,
                              n_threads=self.settings.n_threads, chat_handler=handler,
                              verbose=False)
        except ValueError as exc:
            raise ModelFileError(f"llama.cpp cannot load {model.path}: {exc}") from None
        self.stats["load_ms"] = round((time.monotonic() - started) * 1000)
        log.info("llama_cpp loaded %s in %d ms", model.path.name, self.stats["load_ms"])
        return self._llm

    def load(self) -> None:
        """Verify and load the model now (the service does it in the background at start)."""
        with self._lock:
            self._load()

    def complete(self, messages: list[dict[str, Any]], schema: dict[str, Any]) -> str:
        """The model's reply text, constrained by `schema`."""
        with self._lock:
            llm = self._load()
            started = time.monotonic()
            try:
                out = llm.create_chat_completion(
                    messages=messages,
                    response_format={"type": "json_object", "schema": schema},
                    max_tokens=self.settings.max_tokens,
                    temperature=self.settings.temperature,
                )
            except ValueError as exc:  # e.g. the prompt does not fit the context window
                raise BackendUnavailableError(f"llama.cpp: {exc}") from None
        self.stats["calls"] += 1
        self.last_infer_ms = round((time.monotonic() - started) * 1000)
        self.stats["infer_ms_total"] += self.last_infer_ms
        usage = out.get("usage") or {}
        self.stats["prompt_tokens"] += int(usage.get("prompt_tokens", 0))
        self.stats["completion_tokens"] += int(usage.get("completion_tokens", 0))
        choice = out["choices"][0]
        if choice.get("finish_reason") == "length":
            self.stats["truncated"] += 1
        self.last_reply = str(choice["message"].get("content") or "")
        return self.last_reply

    def match(self, inputs: AgentInputs) -> str:
        """The model's Match reply text."""
        return self.complete(match_messages(inputs, vision=self.vision), match_schema(inputs))

    def filter(self, inputs: AgentInputs) -> str:
        """The model's Filter reply text."""
        return self.complete(filter_messages(inputs, vision=self.vision), filter_schema(inputs))

    def close(self) -> None:
        """Free the model and its context."""
        with self._lock:
            if self._llm is not None:
                self._llm.close()
                self._llm = None
