"""Fleet benchmark: telemetry bytes per hour per cell at the default rates, and how fast a queue
built up during an outage drains into a real Mosquitto (TLS, client certificates, QoS 1).

Bytes per hour: the real status, state and plan documents of the reference frame (from a short
in-process run of the loop with the simulated crew), fed to the reporter on a simulated clock at
the default `fleet:` rates for one hour while a member is installed every minute and two events
are stored per minute; every queued message is counted with its topic and MQTT framing (TLS
records add about 2-5 % more).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

#: per message: fixed header (2-5), topic length (2), packet id (2), v5 properties length (1)
MQTT_OVERHEAD = 8


def _real_documents() -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    from appliance.fleet.service import loop_source
    from tests.bench.bench_service import make_loop

    with tempfile.TemporaryDirectory() as tmp:
        loop = make_loop(tmp)
        for _ in range(12):
            loop.cycle()
        source = loop_source(loop)
        docs = source.status(), source.state() or {}, source.plan()
        loop.shutdown()
    return docs


def bytes_per_hour() -> tuple[float, dict[str, int]]:
    """Simulated hour at the default rates: (bytes, messages by topic)."""
    from appliance.fleet.outbox import Outbox
    from appliance.fleet.reporter import CellSource, Reporter
    from appliance.fleet.settings import FleetSettings
    from appliance.fleet.topics import CellTopics
    from appliance.state.store import Store

    status, state, plan = _real_documents()
    ids = list(state.get("installed", [])) + list(state.get("uninstalled", []))
    settings = FleetSettings(enabled=True, site="site", cell="cell1")
    clock = {"t": 0.0}

    def now_state() -> dict[str, Any]:
        n = min(len(ids), int(clock["t"] // 60))
        return {**state, "installed": ids[:n], "uninstalled": ids[n:]}

    def now_status() -> dict[str, Any]:
        n = min(len(ids), int(clock["t"] // 60))
        return {**status, "installed": ids[:n], "uninstalled": ids[n:],
                "cycle": int(clock["t"] * 2), "uptime_s": clock["t"]}

    def now_plan() -> dict[str, Any]:
        return {**plan, "cycle": int(clock["t"] * 2), "step": int(clock["t"] // 60)}

    source = CellSource(now_status, now_state, now_plan, lambda: {"cycles": int(clock["t"] * 2)})
    by_topic: dict[str, int] = {}
    total = 0
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(Path(tmp) / "s.db")
        box = Outbox(store.path, settings.queue_telemetry_max)
        reporter = Reporter(settings, CellTopics("framewright", "site", "cell1"), box, source)
        step = 1.0 / 2.0  # the default loop rate
        while clock["t"] < 3600:
            if int(clock["t"] / 30) != int((clock["t"] - step) / 30):
                store.add_event("installed", "info", "a member was installed", {"n": 1})
            reporter.tick(clock["t"])
            for msg in box.peek(limit=1000):
                name = msg.topic.rsplit("/", 1)[-1]
                by_topic[name] = by_topic.get(name, 0) + 1
                total += len(msg.payload) + len(msg.topic.encode()) + MQTT_OVERHEAD
                box.ack(msg.seq)
            clock["t"] += step
        box.close()
        store.close()
    return total, by_topic


def drain_rate(messages: int = 3000) -> tuple[float, float]:
    """(messages/s, kB/s) emptying an outbox of ``messages`` queued events into Mosquitto."""
    from appliance.fleet.cell import CellLink
    from appliance.fleet.reporter import CellSource
    from appliance.fleet.settings import FleetSettings
    from appliance.state.store import Store
    from tests.fleet.broker import Broker

    with tempfile.TemporaryDirectory() as tmp:
        broker = Broker(Path(tmp) / "broker", [("site", "cell1")])
        broker.start()
        try:
            store = Store(Path(tmp) / "s.db")
            for i in range(messages):
                store.add_event("test", "info", f"event {i} during the outage",
                                {"i": i, "component_id": f"stud_{i % 9}"})
            settings = FleetSettings(enabled=True, site="site", cell="cell1",
                                     broker=broker.settings("site.cell1"), tick_s=0.01)
            source = CellSource(lambda: {}, lambda: None, lambda: {}, lambda: {})
            link = CellLink(settings, "site", store.path, source)
            while link.reporter.tick():  # the queue as the outage left it
                pass
            size = sum(len(m.payload) for m in link.outbox.peek(limit=messages + 100))
            queued = sum(link.outbox.depth().values())
            link.link.start()
            link.link.wait_connected(10)
            start = time.perf_counter()
            if not link.drainer.wait_empty(120):
                raise RuntimeError("the queue did not drain")
            took = time.perf_counter() - start
            link.link.stop()
            link.outbox.close()
            store.close()
        finally:
            broker.stop()
    return queued / took, size / 1024 / took


def main() -> None:
    """Print the fleet figures."""
    total, by_topic = bytes_per_hour()
    print(f"fleet_telemetry_bytes_per_hour: {total / 1024:.0f} kB per cell at the default rates "
          f"({json.dumps(by_topic, sort_keys=True)} messages; a member installed every minute)")
    rate, kbps = drain_rate()
    print(f"fleet_queue_drain_rate: {rate:.0f} messages/s ({kbps:.0f} kB/s) after an outage, "
          "QoS 1 over TLS to a local Mosquitto")


if __name__ == "__main__":
    main()
