"""Agent back-end settings: a chain tried in order, one discriminated union per back-end kind."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field


class _Backend(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GeometricSettings(_Backend):
    """Deterministic, offline geometric agent."""

    type: Literal["geometric"] = "geometric"


class LlamaCppSettings(_Backend):
    """A local quantised model run in-process by llama-cpp-python."""

    type: Literal["llama_cpp"] = "llama_cpp"
    model: str = Field(..., description="model name in models/manifest.yaml, or a .gguf path")
    mmproj: str | None = Field(None, description="vision projector (name or path), if any")
    n_ctx: int = Field(8192, ge=512, le=131072)
    n_threads: int | None = Field(None, ge=1, le=64)
    max_tokens: int = Field(4096, ge=16, le=32768)
    temperature: float = Field(0.0, ge=0, le=2)


class OpenAISettings(_Backend):
    """Any OpenAI-compatible chat-completions server (cloud VLM or llama.cpp's server)."""

    type: Literal["openai"] = "openai"
    base_url: str = Field(..., description="e.g. http://127.0.0.1:8080/v1")
    model: str = Field(..., min_length=1)
    api_key_file: Path | None = Field(None, description="file holding the API key (never inline)")
    timeout_s: float = Field(30.0, gt=0, le=600)
    retries: int = Field(2, ge=0, le=10)
    backoff_s: float = Field(0.5, ge=0, le=60)
    breaker_failures: int = Field(3, ge=1, le=100, description="failures that open the breaker")
    breaker_reset_s: float = Field(60.0, gt=0, le=3600, description="open time before a retry")
    max_tokens: int = Field(4096, ge=16, le=32768)
    vision: bool = Field(True, description="send images (a VLM); false: SCM and rectangles as text")
    response_format: Literal["json_schema", "json_object"] = Field(
        "json_schema", description="json_schema: OpenAI's form; json_object: the schema in "
        "llama.cpp's form (llama-cpp-python's llama_cpp.server accepts only this one)")


class OnnxSettings(_Backend):
    """The learned Match agent: an ONNX model run by onnxruntime (Filter: the geometric one)."""

    type: Literal["onnx"] = "onnx"
    model: str = Field("match-mlp", description="model name in models/manifest.yaml")
    threshold: float = Field(0.5, gt=0, lt=1, description="P(installed) that counts as installed")
    n_threads: int = Field(1, ge=1, le=64)


class ScriptedSettings(_Backend):
    """The scripted VLM that ships in the package (simulator, tests, field service)."""

    type: Literal["scripted"] = "scripted"
    behaviour: Literal[
        "good", "oracle", "malformed_json", "wrong_ids", "schema_violation", "unavailable"
    ] = Field("good", description="good = footprint overlap; oracle = the frame's truth.json")


BackendSettings = Annotated[
    GeometricSettings | LlamaCppSettings | OpenAISettings | OnnxSettings | ScriptedSettings,
    Field(discriminator="type"),
]


def _default_chain() -> list[BackendSettings]:
    """The geometric back-end alone."""
    return [GeometricSettings()]


class AgentsSettings(BaseModel):
    """Agent back-ends, tried in the configured order; the last one should be `geometric`."""

    model_config = ConfigDict(extra="forbid")

    chain: list[BackendSettings] = Field(default_factory=_default_chain, min_length=1, max_length=8)
    use_filter: bool = Field(True, description="run the Filter agent (M+F) before matching")
    invalid_retries: int = Field(1, ge=0, le=5, description="retries of an invalid reply")
