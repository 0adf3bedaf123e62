"""/metrics in the Prometheus text format: stage latency, back-end fallbacks, replanning."""

from __future__ import annotations

from typing import Any

_HEALTH = {"ok": 0, "booting": 1, "attention": 2, "degraded": 3, "fault": 4}


def _line(name: str, value: float, labels: dict[str, str] | None = None) -> str:
    if labels:
        inner = ",".join(f'{k}="{v}"' for k, v in sorted(labels.items()))
        return f"{name}{{{inner}}} {value:g}"
    return f"{name} {value:g}"


def prometheus_text(loop: Any) -> str:
    """The service's metrics as Prometheus exposition text."""
    out: list[str] = []

    def block(name: str, kind: str, help_text: str, rows: list[str]) -> None:
        out.extend([f"# HELP {name} {help_text}", f"# TYPE {name} {kind}", *rows])

    timer = loop.timer
    block("framewright_stage_seconds", "summary", "Latency of each loop stage",
          [_line("framewright_stage_seconds_sum", timer.total_s[s], {"stage": s})
           for s in sorted(timer.count)]
          + [_line("framewright_stage_seconds_count", timer.count[s], {"stage": s})
             for s in sorted(timer.count)])
    block("framewright_stage_last_seconds", "gauge", "Latency of the last run of each stage",
          [_line("framewright_stage_last_seconds", v, {"stage": s})
           for s, v in sorted(timer.last_s.items())])
    block("framewright_cycles_total", "counter", "Loop cycles run", [_line(
        "framewright_cycles_total", loop.cycle_no)])
    for name, help_text in (("replans", "Replanning events"),
                            ("backend_fallbacks", "Agent runs answered by a fallback back-end"),
                            ("agent_runs", "Times the agent chain was asked"),
                            ("confirmations", "Crew confirmations stored")):
        block(f"framewright_{name}_total", "counter", help_text,
              [_line(f"framewright_{name}_total", loop.counters[name])])
    chain = getattr(loop.services, "extra", {}).get("chain")
    if chain is not None:
        block("framewright_backend_calls_total", "counter", "Agent back-end calls by outcome",
              [_line("framewright_backend_calls_total", n, {"key": k})
               for k, n in sorted(chain.counters.items())])
    block("framewright_installed_components", "gauge", "Components installed now",
          [_line("framewright_installed_components", len(loop.installed))])
    block("framewright_health", "gauge", "0 ok, 1 booting, 2 attention, 3 degraded, 4 fault",
          [_line("framewright_health", _HEALTH[loop.health.overall()])])
    block("framewright_part_up", "gauge", "1 when the part works",
          [_line("framewright_part_up", 1 if p.status == "ok" else 0, {"part": n})
           for n, p in sorted(loop.health.parts.items())])
    block("framewright_sse_clients", "gauge", "Connected event-stream clients",
          [_line("framewright_sse_clients", loop.hub.clients)])
    return "\n".join(out) + "\n"
