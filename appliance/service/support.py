"""Small pieces of the loop: stage timing, part errors, plan and event descriptions."""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import Any

from appliance.errors import FramewrightError
from appliance.service.jsonable import to_jsonable


def plan_key(plan_json: Any) -> Any:
    """A plan without its iteration counter (a new `t` alone is no plan change)."""
    if isinstance(plan_json, dict):
        return {k: v for k, v in plan_json.items() if k not in ("t", "replanned", "edit_distance")}
    return plan_json


def describe_event(event: Any) -> str:
    """A short text for an event flag ('human_install: stud_7')."""
    data = to_jsonable(event)
    if isinstance(data, dict) and "kinds" in data:
        parts = []
        for kind in data["kinds"]:
            key = {"human_install": "human_installs", "human_removal": "human_removals",
                   "unexplained_change": "unexplained"}.get(kind)
            ids = data.get(key, []) if key else [f["component_id"] for f in
                                                 data.get("robot_failures", [])]
            parts.append(f"{kind}: {', '.join(ids)}")
        return "; ".join(parts) or "event"
    return str(event)[:200]


def _part_errors() -> tuple[type[BaseException], ...]:
    """Errors a part (camera, cobot, back-end) raises when it fails, not when the code is wrong."""
    errors: list[type[BaseException]] = [FramewrightError, OSError, TimeoutError]
    try:
        import can

        errors.append(can.CanError)
    except ImportError:
        pass
    return tuple(errors)


PART_ERRORS = _part_errors()


class StageTimer:
    """Per-stage latency totals for /metrics."""

    def __init__(self) -> None:
        self.count: Counter[str] = Counter()
        self.total_s: defaultdict[str, float] = defaultdict(float)
        self.last_s: dict[str, float] = {}

    def add(self, stage: str, seconds: float) -> None:
        """Record one run of a stage."""
        self.count[stage] += 1
        self.total_s[stage] += seconds
        self.last_s[stage] = seconds
