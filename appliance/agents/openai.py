"""The `openai` back-end: any OpenAI-compatible /v1/chat/completions server (httpx).

A cloud VLM or llama.cpp's own server on the box. Images go as base64 PNG data URLs, the
reply schema as a ``json_schema`` response format. Connection errors and 5xx/429 answers
are retried with exponential back-off; a timeout is not retried (a hung server would cost
``retries + 1`` timeouts per frame). Failed calls feed a circuit breaker: once open, calls
fail at once with :class:`BackendUnavailableError` until a half-open probe succeeds.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from appliance.agents.base import (
    AgentBackend,
    AgentInputs,
    BackendUnavailableError,
    InvalidReplyError,
)
from appliance.agents.breaker import CircuitBreaker
from appliance.agents.prompting import filter_messages, filter_schema, match_messages, match_schema
from appliance.agents.settings import OpenAISettings

log = logging.getLogger(__name__)


def resolve_key_file(path: Path) -> Path:
    """A relative key file is looked up in systemd's $CREDENTIALS_DIRECTORY when set."""
    creds = os.environ.get("CREDENTIALS_DIRECTORY")
    if not path.is_absolute() and creds:
        return Path(creds) / path
    return path


def strip_fences(text: str) -> str:
    """Remove one surrounding ```json ... ``` fence, which many models add despite the prompt."""
    t = text.strip()
    if t.startswith("```") and t.endswith("```") and t.count("```") == 2:
        t = t[3:-3]
        if t.lower().startswith("json"):
            t = t[4:]
    return t.strip()


class OpenAIBackend(AgentBackend):
    """Match and Filter agents answered by an OpenAI-compatible chat-completions server."""

    name = "openai"

    def __init__(self, settings: OpenAISettings, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 transport: httpx.BaseTransport | None = None) -> None:
        self.settings = settings
        self.breaker = CircuitBreaker(settings.breaker_failures, settings.breaker_reset_s, clock)
        self._sleep = sleep
        self._transport = transport
        self._client: httpx.Client | None = None
        self.stats: Counter[str] = Counter()

    def _api_key(self) -> str | None:
        if self.settings.api_key_file is None:
            return None
        path = resolve_key_file(self.settings.api_key_file)
        try:
            key = path.read_text(encoding="utf-8").strip()
        except OSError as exc:
            raise BackendUnavailableError(f"API key file {path}: {exc.strerror or exc}") from None
        if not key:
            raise BackendUnavailableError(f"API key file {path} is empty")
        return key

    def available(self) -> tuple[bool, str]:
        """False when the key file is unreadable or the breaker is open."""
        try:
            self._api_key()
        except BackendUnavailableError as exc:
            return False, str(exc)
        if self.breaker.state == "open":
            return False, f"circuit breaker open, next probe in {self.breaker.retry_in():.0f} s"
        return True, ""

    def _http(self) -> httpx.Client:
        if self._client is None:
            headers = {"Content-Type": "application/json"}
            key = self._api_key()
            if key:
                headers["Authorization"] = f"Bearer {key}"
            self._client = httpx.Client(base_url=self.settings.base_url.rstrip("/"),
                                        headers=headers, transport=self._transport,
                                        timeout=httpx.Timeout(self.settings.timeout_s))
        return self._client

    def _body(self, messages: list[dict[str, Any]], schema: dict[str, Any],
              schema_name: str) -> dict[str, Any]:
        fmt: dict[str, Any] = (
            {"type": "json_object", "schema": schema}
            if self.settings.response_format == "json_object" else
            {"type": "json_schema", "json_schema": {"name": schema_name, "schema": schema,
                                                    "strict": False}})
        return {
            "model": self.settings.model,
            "messages": messages,
            "max_tokens": self.settings.max_tokens,
            "temperature": 0.0,
            "response_format": fmt,
        }

    def complete(self, messages: list[dict[str, Any]], schema: dict[str, Any],
                 schema_name: str) -> str:
        """One chat completion's reply text, through retries and the breaker."""
        return self._ask(lambda: messages, schema, schema_name)

    def _ask(self, build: Callable[[], list[dict[str, Any]]], schema: dict[str, Any],
             schema_name: str) -> str:
        """Pass the breaker first, so an open one costs no prompt or image encoding."""
        if not self.breaker.allow():
            self.stats["breaker_rejected"] += 1
            raise BackendUnavailableError(
                f"circuit breaker open after repeated failures of {self.settings.base_url}; "
                f"next probe in {self.breaker.retry_in():.0f} s")
        try:
            messages = build()
            client = self._http()
        except BaseException:
            self.breaker.release()  # admitted but never sent: give a probe slot back
            raise
        return self._post(client, self._body(messages, schema, schema_name))

    def _post(self, client: httpx.Client, body: dict[str, Any]) -> str:
        problem = ""
        for attempt in range(self.settings.retries + 1):
            if attempt:
                delay = self.settings.backoff_s * 2 ** (attempt - 1)
                self.stats["retries"] += 1
                self._sleep(delay)
            self.stats["requests"] += 1
            started = time.monotonic()
            try:
                resp = client.post("/chat/completions", json=body)
            except httpx.TimeoutException:
                self.stats["timeouts"] += 1
                self.breaker.record_failure()
                raise BackendUnavailableError(
                    f"{self.settings.base_url}: no reply within {self.settings.timeout_s} s"
                ) from None
            except httpx.TransportError as exc:
                self.stats["link_errors"] += 1
                problem = f"{self.settings.base_url}: {type(exc).__name__}: {exc}"
            else:
                self.stats["latency_ms_total"] += round((time.monotonic() - started) * 1000)
                if resp.status_code < 400:
                    self.breaker.record_success()
                    return self._content(resp)
                if resp.status_code != 429 and resp.status_code < 500:
                    self.breaker.record_success()  # the link works; the request was refused
                    raise BackendUnavailableError(
                        f"{self.settings.base_url}: HTTP {resp.status_code}: {resp.text[:200]}")
                self.stats["server_errors"] += 1
                problem = f"{self.settings.base_url}: HTTP {resp.status_code}"
            self.breaker.record_failure()
            log.warning("openai attempt %d failed: %s", attempt + 1, problem)
            if self.breaker.state == "open":
                break
        raise BackendUnavailableError(problem)

    def _content(self, resp: httpx.Response) -> str:
        try:
            data = resp.json()
            message = data["choices"][0]["message"]
            content = message["content"]
        except (json.JSONDecodeError, KeyError, IndexError, TypeError):
            raise InvalidReplyError(f"not a chat-completion response: {resp.text[:120]!r}") from None
        if not isinstance(content, str):
            raise InvalidReplyError("chat-completion content is not text")
        usage = data.get("usage") or {}
        self.stats["prompt_tokens"] += int(usage.get("prompt_tokens", 0) or 0)
        self.stats["completion_tokens"] += int(usage.get("completion_tokens", 0) or 0)
        if data["choices"][0].get("finish_reason") == "length":
            self.stats["truncated"] += 1
        return strip_fences(content)

    def match(self, inputs: AgentInputs) -> str:
        """The server's Match reply text."""
        return self._ask(lambda: match_messages(inputs, vision=self.settings.vision),
                         match_schema(inputs), "match_reply")

    def filter(self, inputs: AgentInputs) -> str:
        """The server's Filter reply text."""
        return self._ask(lambda: filter_messages(inputs, vision=self.settings.vision),
                         filter_schema(inputs), "filter_reply")

    def close(self) -> None:
        """Close the HTTP connection pool."""
        if self._client is not None:
            self._client.close()
            self._client = None
