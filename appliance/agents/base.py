"""The agent back-end interface and the chain that validates replies and falls back.

A back-end returns a *raw* reply (text, dict or model); the chain validates it against the
schemas and the inputs (known ids only, one decision per component), retries an invalid
reply, then moves to the next back-end. Every step is logged and counted.
"""

from __future__ import annotations

import json
import logging
from abc import ABC, abstractmethod
from collections import Counter
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from appliance.agents.schemas import FilterReply, MatchReply
from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.errors import FramewrightError
from appliance.loading import load_class
from appliance.perception.model import Perception

log = logging.getLogger(__name__)

R = TypeVar("R", bound=BaseModel)


class AgentError(FramewrightError):
    """Root of agent errors."""


class BackendUnavailableError(AgentError):
    """The back-end cannot run here (missing library or model, link down, breaker open)."""


class InvalidReplyError(AgentError):
    """A reply failed schema or semantic validation."""


@dataclass
class AgentInputs:
    """What the Match and Filter agents see for one frame."""

    design: Design
    perception: Perception
    frame: Frame | None = None
    design_image: np.ndarray | None = None  # RGB
    perception_image: np.ndarray | None = None  # RGB
    # "design_aligned": the paper's M / M+F; "base": raw RGB instead of the perception image
    mode: Literal["design_aligned", "base"] = "design_aligned"


class AgentBackend(ABC):
    """One way of answering the Match and Filter prompts."""

    name: ClassVar[str]

    def available(self) -> tuple[bool, str]:
        """Whether this back-end can run here, and if not, why."""
        return True, ""

    @abstractmethod
    def match(self, inputs: AgentInputs) -> Any:
        """Raw Match agent reply (JSON text, dict or MatchReply)."""

    @abstractmethod
    def filter(self, inputs: AgentInputs) -> Any:
        """Raw Filter agent reply (JSON text, dict or FilterReply)."""

    def close(self) -> None:  # noqa: B027 - an optional hook, a no-op by default
        """Release models, connections."""


# name -> (module, class); imported only when asked for (a missing library breaks one back-end)
BACKENDS: dict[str, tuple[str, str]] = {
    "geometric": ("appliance.agents.geometric", "GeometricBackend"),
    "llama_cpp": ("appliance.agents.llama_cpp", "LlamaCppBackend"),
    "openai": ("appliance.agents.openai", "OpenAIBackend"),
    "onnx": ("appliance.agents.learned.backend", "OnnxBackend"),
    "scripted": ("appliance.agents.scripted", "ScriptedBackend"),
}


def create_backend(settings: Any) -> AgentBackend:
    """Instantiate the back-end a settings model names (`settings.type`)."""
    backend: AgentBackend = load_class(BACKENDS, settings.type)(settings)
    return backend


def _as_model(raw: Any, model: type[R]) -> R:
    if isinstance(raw, model):
        return model.model_validate(raw.model_dump())
    if isinstance(raw, (str, bytes)):
        try:
            raw = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise InvalidReplyError(f"not JSON: {exc.msg} at char {exc.pos}") from None
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise InvalidReplyError(
            f"schema violation at {'.'.join(map(str, err['loc']))}: {err['msg']}"
        ) from None


def validate_match(raw: Any, inputs: AgentInputs) -> MatchReply:
    """Schema-check a Match reply and check it against the design and the rectangles."""
    reply = _as_model(raw, MatchReply)
    ids = set(inputs.design.ids())
    rects = {r.id for r in inputs.perception.rectangles}
    seen: set[str] = set()
    for m in reply.component_matches:
        if m.component_id not in ids:
            raise InvalidReplyError(f"unknown component_id {m.component_id!r}")
        if m.component_id in seen:
            raise InvalidReplyError(f"component {m.component_id!r} decided twice")
        seen.add(m.component_id)
        if m.matched_to is not None and m.matched_to not in rects:
            raise InvalidReplyError(f"{m.component_id}: matched_to {m.matched_to!r} is no rectangle")
        if m.matched_to is not None and m.match_status in ("not_matched", "inferred_installed"):
            raise InvalidReplyError(f"{m.component_id}: {m.match_status} but matched_to "
                                    f"{m.matched_to!r} (Appendix A: matched_to must be null)")
        if (m.inference_type is None) != (m.match_status != "inferred_installed"):
            raise InvalidReplyError(f"{m.component_id}: inference_type {m.inference_type!r} "
                                    f"does not fit match_status {m.match_status!r}")
    missing = ids - seen
    if missing:
        raise InvalidReplyError(f"no decision for {len(missing)} components, e.g. {min(missing)!r}")
    unknown = set(reply.filtered_rectangles) - rects
    if unknown:
        raise InvalidReplyError(f"filtered_rectangles names unknown ids {sorted(unknown)[:3]}")
    return reply


def validate_filter(raw: Any, inputs: AgentInputs) -> FilterReply:
    """Schema-check a Filter reply; retained ids must be rectangles of this frame."""
    reply = _as_model(raw, FilterReply)
    rects = {r.id for r in inputs.perception.rectangles}
    unknown = set(reply.filtered_rectangles) - rects
    if unknown:
        raise InvalidReplyError(f"retains unknown rectangle ids {sorted(unknown)[:3]}")
    return reply


class AgentChain:
    """Back-ends tried in order; each reply validated, an invalid one retried, then fall back."""

    def __init__(self, backends: list[AgentBackend], invalid_retries: int = 1) -> None:
        if not backends:
            raise ValueError("an agent chain needs at least one back-end")
        self.backends = backends
        self.invalid_retries = invalid_retries
        self.counters: Counter[str] = Counter()
        self.last_errors: dict[str, str] = {}

    def _run(self, kind: str, inputs: AgentInputs) -> tuple[Any, str]:
        validate = validate_match if kind == "match" else validate_filter
        for position, backend in enumerate(self.backends):
            if position:
                self.counters[f"{backend.name}.fallback_in"] += 1
            for attempt in range(self.invalid_retries + 1):
                self.counters[f"{backend.name}.{kind}.calls"] += 1
                try:
                    raw = getattr(backend, kind)(inputs)
                    reply = validate(raw, inputs)
                except InvalidReplyError as exc:
                    self.counters[f"{backend.name}.{kind}.invalid"] += 1
                    self.last_errors[backend.name] = f"invalid reply: {exc}"
                    log.warning("%s %s reply invalid (attempt %d): %s", backend.name, kind,
                                attempt + 1, exc)
                    continue
                except BackendUnavailableError as exc:
                    self.counters[f"{backend.name}.{kind}.unavailable"] += 1
                    self.last_errors[backend.name] = f"unavailable: {exc}"
                    log.warning("%s unavailable for %s: %s", backend.name, kind, exc)
                    break
                self.counters[f"{backend.name}.{kind}.ok"] += 1
                self.last_errors.pop(backend.name, None)
                return reply, backend.name
        raise AgentError(f"every agent back-end failed for {kind}: {self.last_errors}")

    def match(self, inputs: AgentInputs) -> tuple[MatchReply, str]:
        """A validated Match reply and the name of the back-end that gave it."""
        reply, name = self._run("match", inputs)
        return reply, name  # type: ignore[return-value]

    def filter(self, inputs: AgentInputs) -> tuple[FilterReply, str]:
        """A validated Filter reply and the name of the back-end that gave it."""
        reply, name = self._run("filter", inputs)
        return reply, name  # type: ignore[return-value]

    def close(self) -> None:
        for backend in self.backends:
            backend.close()
