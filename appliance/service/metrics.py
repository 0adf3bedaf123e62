"""/metrics through prometheus_client: stage latency, back-end fallbacks, replanning, health,
the store's size on disk and the software version (read from the loop at each scrape)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import (
    CounterMetricFamily,
    GaugeMetricFamily,
    Metric,
    SummaryMetricFamily,
)

from appliance import __version__

_HEALTH = {"ok": 0, "booting": 1, "attention": 2, "degraded": 3, "fault": 4}
COUNTERS = (("replans", "Replanning events"),
            ("backend_fallbacks", "Agent runs answered by a fallback back-end"),
            ("agent_runs", "Times the agent chain was asked"),
            ("confirmations", "Crew confirmations stored"))


class LoopCollector:
    """A prometheus_client collector over one running service loop."""

    def __init__(self, loop: Any) -> None:
        self.loop = loop

    def collect(self) -> Iterator[Metric]:
        """Every metric, from the loop's state now."""
        loop = self.loop
        timer = loop.timer
        stages = SummaryMetricFamily("framewright_stage_seconds", "Latency of each loop stage",
                                     labels=["stage"])
        for stage in sorted(timer.count):
            stages.add_metric([stage], timer.count[stage], timer.total_s[stage])
        yield stages
        yield _labelled(GaugeMetricFamily, "framewright_stage_last_seconds",
                        "Latency of the last run of each stage", "stage", timer.last_s)
        yield CounterMetricFamily("framewright_cycles", "Loop cycles run", value=loop.cycle_no)
        for name, help_text in COUNTERS:
            yield CounterMetricFamily(f"framewright_{name}", help_text,
                                      value=loop.counters[name])
        chain = getattr(loop.services, "extra", {}).get("chain")
        if chain is not None:
            yield _labelled(CounterMetricFamily, "framewright_backend_calls",
                            "Agent back-end calls by outcome", "key", chain.counters)
        yield GaugeMetricFamily("framewright_installed_components", "Components installed now",
                                value=len(loop.installed))
        yield GaugeMetricFamily("framewright_health",
                                "0 ok, 1 booting, 2 attention, 3 degraded, 4 fault",
                                value=_HEALTH[loop.health.overall()])
        yield _labelled(GaugeMetricFamily, "framewright_part_up", "1 when the part works",
                        "part", {n: 1 if p.status == "ok" else 0
                                 for n, p in loop.health.parts.items()})
        yield GaugeMetricFamily("framewright_sse_clients", "Connected event-stream clients",
                                value=loop.hub.clients)
        yield GaugeMetricFamily("framewright_store_bytes",
                                "Size of the store on disk (database and WAL)",
                                value=loop.store.size_bytes())
        info = GaugeMetricFamily("framewright_build_info", "The software version running",
                                 labels=["version"])
        info.add_metric([__version__], 1)
        yield info
        if getattr(loop, "fleet", None) is not None:
            from appliance.fleet.metrics import fleet_metrics

            yield from fleet_metrics(loop.fleet)


def _labelled(kind: Any, name: str, help_text: str, label: str,
              values: dict[str, float]) -> Metric:
    family = kind(name, help_text, labels=[label])
    for key, value in sorted(values.items()):
        family.add_metric([key], value)
    return family  # type: ignore[no-any-return]


def prometheus_text(loop: Any) -> str:
    """The service's metrics as Prometheus exposition text."""
    registry = CollectorRegistry(auto_describe=False)
    registry.register(LoopCollector(loop))  # type: ignore[arg-type]
    return generate_latest(registry).decode()
