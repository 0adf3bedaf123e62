"""The fleet link's part of /metrics: link state, queue depth and publish counters."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric


def fleet_metrics(link: Any) -> Iterator[Metric]:
    """Metrics of a CellLink (or of a link that could not start)."""
    health = link.health()
    yield GaugeMetricFamily("framewright_fleet_connected", "1 while the MQTT broker is connected",
                            value=1 if health.get("connected") else 0)
    queue = GaugeMetricFamily("framewright_fleet_queue", "Messages waiting in the outbox",
                              labels=["kind"])
    for kind, n in sorted((health.get("queue") or {}).items()):
        queue.add_metric([kind], n)
    yield queue
    yield GaugeMetricFamily("framewright_fleet_unacknowledged",
                            "Messages handed to the broker and not yet acknowledged",
                            value=health.get("unacknowledged", 0))
    counters = link.counters()
    for key, help_text in (("sent", "Messages handed to the broker"),
                           ("acked", "Messages the broker acknowledged (PUBACK)"),
                           ("dropped", "Telemetry messages dropped from a full queue"),
                           ("connects", "Connections made to the broker")):
        yield CounterMetricFamily(f"framewright_fleet_{key}", help_text,
                                  value=counters.get(key, 0))
    offers = CounterMetricFamily("framewright_fleet_offers", "Design bundles offered over MQTT",
                                 labels=["outcome"])
    offers.add_metric(["taken"], counters.get("offers_taken", 0))
    offers.add_metric(["refused"], counters.get("offers_refused", 0))
    yield offers
