"""A small OpenAI-compatible chat-completions server that serves scripted behaviours.

It ships in the package: tests start it on loopback (port 0) to drive the `openai` back-end
through real HTTP, and field service runs it to check a box's link and fallback handling
without a model::

    python -m appliance.agents.vlm_server --port 8080 --behaviour good

Behaviours: ``good`` (footprint-overlap replies built from the request's own JSON blocks),
``malformed_json``, ``wrong_ids``, ``schema_violation``, ``slow`` (replies after
``delay_s``), ``hang`` (accepts and never replies), ``http_500``, ``bad_envelope``
(HTTP 200 that is not a chat completion). A queue of behaviours is served first, one per
request; then the default.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from collections import deque
from collections.abc import Iterable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from appliance.agents.prompting import extract_blocks
from appliance.agents.scripted import faulty_reply, overlap_filter, overlap_match

SERVER_BEHAVIOURS = ("good", "malformed_json", "wrong_ids", "schema_violation", "slow", "hang",
                     "http_500", "bad_envelope")


def request_kind(body: dict[str, Any]) -> str:
    """`match` or `filter`, from the response format's schema name or the message blocks."""
    fmt = body.get("response_format") or {}
    name = str((fmt.get("json_schema") or {}).get("name", ""))
    if name.startswith(("match", "filter")):
        return "match" if name.startswith("match") else "filter"
    return "match" if "SCM" in request_blocks(body) else "filter"


def request_blocks(body: dict[str, Any]) -> dict[str, Any]:
    """The `### NAME JSON` blocks of every text part of the request's messages."""
    blocks: dict[str, Any] = {}
    for message in body.get("messages", []):
        content = message.get("content")
        parts = [content] if isinstance(content, str) else [
            p.get("text", "") for p in content or [] if isinstance(p, dict)]
        for text in parts:
            blocks.update(extract_blocks(text))
    return blocks


def reply_text(behaviour: str, body: dict[str, Any]) -> str:
    """The assistant content a behaviour sends for this request."""
    kind, blocks = request_kind(body), request_blocks(body)
    scm, rects = blocks.get("SCM"), blocks.get("RECTANGLES", [])
    if behaviour in ("good", "slow"):
        if kind == "match":
            if scm is None:
                return json.dumps({"filtered_rectangles": [], "component_matches": []})
            return json.dumps(overlap_match(scm, rects))
        extent = (blocks.get("FRAME") or {}).get("extent_in")
        return json.dumps(overlap_filter(None, rects, extent))
    return faulty_reply(kind, behaviour, scm, rects)


def completion(content: str, model: str) -> dict[str, Any]:
    """A chat.completion response object around `content`."""
    return {
        "id": f"chatcmpl-{time.monotonic_ns()}",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [{"index": 0, "finish_reason": "stop",
                     "message": {"role": "assistant", "content": content}}],
        "usage": {"prompt_tokens": 0, "completion_tokens": len(content) // 4,
                  "total_tokens": len(content) // 4},
    }


class VLMServer:
    """The scripted chat-completions server, run in a background thread."""

    def __init__(self, behaviours: Iterable[str] = (), default: str = "good",
                 host: str = "127.0.0.1", port: int = 0, delay_s: float = 1.0,
                 api_key: str | None = None) -> None:
        for b in [*behaviours, default]:
            if b not in SERVER_BEHAVIOURS:
                raise ValueError(f"unknown behaviour {b!r}; known: {', '.join(SERVER_BEHAVIOURS)}")
        self.queue: deque[str] = deque(behaviours)
        self.default = default
        self.delay_s = delay_s
        self.api_key = api_key
        self.requests: list[dict[str, Any]] = []
        self.served: list[str] = []
        self._lock = threading.Lock()
        self._release = threading.Event()
        self._httpd = ThreadingHTTPServer((host, port), self._handler_class())
        self._httpd.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def base_url(self) -> str:
        """`http://host:port/v1`."""
        host, port = self._httpd.server_address[:2]
        host = host.decode() if isinstance(host, bytes) else host
        return f"http://{host}:{port}/v1"

    def next_behaviour(self) -> str:
        """Pop the next queued behaviour (or the default)."""
        with self._lock:
            behaviour = self.queue.popleft() if self.queue else self.default
            self.served.append(behaviour)
            return behaviour

    def start(self) -> VLMServer:
        """Serve in a daemon thread; returns self."""
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(0.05,),
                                        name="vlm-server", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Release hung requests, stop serving and close the socket."""
        self._release.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> VLMServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                return

            def _send(self, status: int, payload: bytes, ctype: str = "application/json") -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)

            def do_GET(self) -> None:  # noqa: N802
                if self.path.rstrip("/").endswith("/models"):
                    data = {"object": "list", "data": [{"id": "scripted", "object": "model"}]}
                    self._send(200, json.dumps(data).encode())
                elif self.path == "/health":
                    self._send(200, b'{"status":"ok"}')
                else:
                    self._send(404, b'{"error":"not found"}')

            def do_POST(self) -> None:  # noqa: N802
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length)
                if not self.path.rstrip("/").endswith("/chat/completions"):
                    self._send(404, b'{"error":"not found"}')
                    return
                if server.api_key and self.headers.get("Authorization") != f"Bearer {server.api_key}":
                    self._send(401, b'{"error":"invalid api key"}')
                    return
                try:
                    body = json.loads(raw)
                except json.JSONDecodeError:
                    self._send(400, b'{"error":"request is not JSON"}')
                    return
                with server._lock:
                    server.requests.append(body)
                behaviour = server.next_behaviour()
                if behaviour == "hang":
                    server._release.wait()
                    self.close_connection = True
                    return
                if behaviour == "slow" and server._release.wait(server.delay_s):
                    return
                if behaviour == "http_500":
                    self._send(500, b'{"error":"scripted server error"}')
                elif behaviour == "bad_envelope":
                    self._send(200, b"<html>proxy error</html>", "text/html")
                else:
                    doc = completion(reply_text(behaviour, body), str(body.get("model", "")))
                    self._send(200, json.dumps(doc).encode())

        return Handler


def main(argv: list[str] | None = None) -> int:
    """Run the scripted server in the foreground (field service)."""
    parser = argparse.ArgumentParser(prog="python -m appliance.agents.vlm_server",
                                     description="Scripted OpenAI-compatible VLM server.")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8080)
    parser.add_argument("--behaviour", choices=SERVER_BEHAVIOURS, default="good")
    parser.add_argument("--delay-s", type=float, default=5.0, help="delay of `slow` replies")
    args = parser.parse_args(argv)
    server = VLMServer(default=args.behaviour, host=args.host, port=args.port,
                       delay_s=args.delay_s)
    print(f"scripted VLM server ({args.behaviour}) on {server.base_url}", flush=True)
    try:
        server._httpd.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server._release.set()
        server._httpd.server_close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
