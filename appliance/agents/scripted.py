"""The scripted VLM: a virtual back-end that ships in the package (tests, simulator, service).

Replies come from a queue or a function given in code; when the queue is empty, from a named
behaviour. The behaviours are shared with the loopback chat-completions server
(:mod:`appliance.agents.vlm_server`): ``good`` answers by plain footprint overlap, ``oracle``
answers from the frame's ground truth (simulator datasets), the others are the failure modes a
real model shows (malformed JSON, unknown ids, schema violations, an unreachable model).
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, Literal

from appliance.agents.base import AgentBackend, AgentInputs, BackendUnavailableError
from appliance.agents.prompting import rectangles_payload, scm_payload

Behaviour = Literal["good", "oracle", "malformed_json", "wrong_ids", "schema_violation",
                    "unavailable"]
BEHAVIOURS: tuple[str, ...] = Behaviour.__args__  # type: ignore[attr-defined]
Script = Callable[[AgentInputs], Any] | Iterable[Any] | None


def _angle_gap(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def _best_rectangle(comp: dict[str, Any], rects: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The rectangle lying on this component's footprint, if any (centre, angle, length)."""
    x0, y0, x1, y1 = comp["bounding_box"]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    best, best_d = None, math.inf
    for r in rects:
        rx, ry = r["center"]
        if not (x0 - 1.0 <= rx <= x1 + 1.0 and y0 - 1.0 <= ry <= y1 + 1.0):
            continue
        if _angle_gap(r["orientation_deg"], comp["orientation_deg"]) > 15.0:
            continue
        if not 0.4 <= r["size"][0] / max(comp["length"], 1e-6) <= 1.6:
            continue
        d = math.hypot(rx - cx, ry - cy)
        if d < best_d:
            best, best_d = r, d
    return best


def overlap_match(scm: dict[str, Any], rects: list[dict[str, Any]],
                  installed: set[str] | None = None) -> dict[str, Any]:
    """A Match reply (dict) by footprint overlap; with `installed`, the truth decides status."""
    matches: list[dict[str, Any]] = []
    used_by_type: dict[str, str] = {}
    for comp in scm["components"]:
        rect = _best_rectangle(comp, rects)
        if rect is not None and used_by_type.setdefault(rect["id"], comp["type"]) != comp["type"]:
            rect = None  # one rectangle, one component type (Appendix A 3.3)
        ok = rect is not None if installed is None else comp["component_id"] in installed
        entry: dict[str, Any] = {"component_id": comp["component_id"],
                                 "design_rectangle_id": comp.get("design_rectangle_id"),
                                 "matched_to": None, "inference_type": None}
        if ok and rect is not None:
            ratio = rect["size"][0] / max(comp["length"], 1e-6)
            entry.update(match_status="matched_with_high_confidence" if ratio > 0.8
                         else "partial_match", matched_to=rect["id"],
                         reason=f"centre and orientation agree with {rect['id']}")
        elif ok:
            entry.update(match_status="inferred_installed", inference_type="dependency_inference",
                         reason="installed but no rectangle on its footprint")
        else:
            entry.update(match_status="not_matched", reason="no rectangle on its footprint")
        matches.append(entry)
    used = {m["matched_to"] for m in matches if m["matched_to"]}
    return {"filtered_rectangles": [r["id"] for r in rects if r["id"] not in used],
            "component_matches": matches}


def overlap_filter(scm: dict[str, Any] | None, rects: list[dict[str, Any]],
                   extent: list[float] | None = None) -> dict[str, Any]:
    """A Filter reply (dict): keep rectangles inside the frame extent (and on a member)."""
    keep = []
    for r in rects:
        if extent is not None:
            x0, y0, x1, y1 = extent
            rx, ry = r["center"]
            if not (x0 - 2 <= rx <= x1 + 2 and y0 - 2 <= ry <= y1 + 2):
                continue
        if scm is not None and not any(_best_rectangle(c, [r]) for c in scm["components"]):
            continue
        keep.append(r["id"])
    return {"filtered_rectangles": keep}


def faulty_reply(kind: str, behaviour: str, scm: dict[str, Any] | None,
                 rects: list[dict[str, Any]]) -> str:
    """The reply text of a failure behaviour (what a misbehaving model sends)."""
    good: dict[str, Any] = (overlap_match(scm, rects) if kind == "match" and scm
                            else overlap_filter(None, rects))
    if behaviour == "malformed_json":
        return json.dumps(good)[:-7] + ", ...\n```"
    if behaviour == "wrong_ids":
        if kind == "match":
            good["component_matches"][0]["component_id"] = "stud_999"
        else:
            good["filtered_rectangles"] = ["P999"]
        return json.dumps(good)
    if behaviour == "schema_violation":
        if kind == "match":
            good["component_matches"][0]["match_status"] = "probably_installed"
            good["confidence"] = 0.9
        else:
            good["filtered_rectangles"] = "P0,P1"
        return json.dumps(good)
    raise ValueError(f"not a faulty behaviour: {behaviour!r}")


def behaviour_reply(kind: str, behaviour: str, inputs: AgentInputs) -> str:
    """The reply text of a named behaviour for these inputs."""
    scm, rects = scm_payload(inputs.design), rectangles_payload(inputs)
    if behaviour == "unavailable":
        raise BackendUnavailableError("scripted back-end set to 'unavailable'")
    if behaviour in ("good", "oracle"):
        installed = None
        if behaviour == "oracle":
            truth = inputs.frame.truth if inputs.frame is not None else None
            if not truth or "installed" not in truth:
                raise BackendUnavailableError("the oracle behaviour needs a frame with truth")
            installed = set(truth["installed"])
        if kind == "match":
            return json.dumps(overlap_match(scm, rects, installed))
        if installed is not None:
            comps = [c for c in scm["components"] if c["component_id"] in installed]
            return json.dumps(overlap_filter({"components": comps}, rects))
        x0, y0, x1, y1 = inputs.design.extent()
        return json.dumps(overlap_filter(None, rects, [x0, y0, x1, y1]))
    return faulty_reply(kind, behaviour, scm, rects)


class ScriptedBackend(AgentBackend):
    """Replies from a queue or a function, then from a named behaviour."""

    name = "scripted"

    def __init__(self, settings: Any = None, *, match: Script = None, filter: Script = None,
                 name: str | None = None) -> None:
        self.behaviour: str = getattr(settings, "behaviour", "good")
        if self.behaviour not in BEHAVIOURS:
            raise ValueError(f"unknown scripted behaviour {self.behaviour!r}")
        if name:
            self.name = name  # type: ignore[misc]
        self._scripts = {"match": self._queue(match), "filter": self._queue(filter)}
        self.calls: list[str] = []

    @staticmethod
    def _queue(script: Script) -> deque[Any] | Callable[[AgentInputs], Any]:
        if script is None:
            return deque()
        if callable(script):
            return script
        return deque(script)

    def push(self, kind: str, *replies: Any) -> None:
        """Queue more replies for `match` or `filter`."""
        queue = self._scripts[kind]
        if not isinstance(queue, deque):
            raise TypeError(f"{kind} is scripted by a function, not a queue")
        queue.extend(replies)

    def _reply(self, kind: str, inputs: AgentInputs) -> Any:
        self.calls.append(kind)
        script = self._scripts[kind]
        if not isinstance(script, deque):
            return script(inputs)
        if not script:
            return behaviour_reply(kind, self.behaviour, inputs)
        item = script.popleft()
        if isinstance(item, BaseException):
            raise item
        return item(inputs) if callable(item) else item

    def match(self, inputs: AgentInputs) -> Any:
        """The next scripted Match reply."""
        return self._reply("match", inputs)

    def filter(self, inputs: AgentInputs) -> Any:
        """The next scripted Filter reply."""
        return self._reply("filter", inputs)
