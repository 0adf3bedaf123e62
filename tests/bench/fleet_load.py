"""`make fleet-load`: a thousand cells through a real Mosquitto on loopback, with real TLS.

Debian's mosquitto runs with Debian's main config and the shipped drop-in (tests/fleet/broker.py);
the fleet page is a real `framewright fleet` process. The cells are the real fleet code
(CellLink: store, reporter, outbox, drainer, MQTT link, birth and will), each with its own
SQLite store and certificate, many of them multiplexed on one thread in each of a few worker
processes (paho driven by one selector instead of a thread per client). Halfway the broker is
stopped and started again, later the page is SIGKILLed and started again. At the end every
event each cell stored is looked up on the page.

    python -m tests.bench.fleet_load [--cells 1000] [--seconds 120] [--workers 4]
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[2]
COMPONENTS = [f"m{i:02d}" for i in range(40)]


def _cells(count: int) -> list[tuple[str, str]]:
    per_site = 100
    return [(f"site{i // per_site:02d}", f"cell{i % per_site:03d}") for i in range(count)]


# -- one worker process: many cells on one thread ---------------------------------------------
@dataclass
class SimCell:
    """One cell: the real CellLink over its own store, driven by the worker's loop."""

    link: Any
    store: Any
    every_s: float
    next_event: float
    installed: list[str] = field(default_factory=list)
    retry_at: float = 0.0
    backoff_s: float = 1.0

    def event(self) -> None:
        n = len(self.installed)
        if n < len(COMPONENTS):
            self.installed.append(COMPONENTS[n])
        self.store.add_event("install", "info", f"event {n}", {"n": n})


def _source(cell: SimCell, site: str, name: str) -> Any:
    from appliance.fleet.reporter import CellSource

    return CellSource(
        status=lambda: {"site": site, "design": f"wall-{name}", "health": "ok",
                        "installed": list(cell.installed), "components": COMPONENTS},
        state=lambda: {"installed": list(cell.installed),
                       "uninstalled": COMPONENTS[len(cell.installed):]},
        plan=lambda: {"frontier": COMPONENTS[len(cell.installed):][:3]},
        metrics=lambda: {"cycles": len(cell.installed)})


def _make_cell(spec: dict[str, Any], site: str, name: str, seed: float) -> SimCell:
    from appliance.fleet.cell import CellLink
    from appliance.fleet.settings import BrokerSettings, FleetSettings
    from appliance.state.store import Store

    folder = Path(spec["root"]) / "cells" / f"{site}.{name}"
    store = Store(folder / "store.db")
    broker = BrokerSettings.model_validate({
        "host": "127.0.0.1", "port": spec["port"], "keepalive_s": 30,
        "tls": {"ca_file": folder / "ca.crt", "cert_file": folder / "box.crt",
                "key_file": folder / "box.key"}})
    settings = FleetSettings(enabled=True, site=site, cell=name, broker=broker,
                             tick_s=spec["tick_s"], state_every_s=5, status_every_s=30,
                             metrics_every_s=60, accept_designs=False)
    now = time.monotonic()
    cell = SimCell(None, store, spec["event_every_s"], now + seed * spec["event_every_s"])
    cell.link = CellLink(settings, site, store.path, _source(cell, site, name))
    return cell


def _drive(cells: list[SimCell], spec: dict[str, Any], generate: threading.Event,
           done: threading.Event) -> None:
    """Connect, read, write, keep alive and tick every cell until ``done``."""
    for c in cells:
        c.link.start(background=False)
    selector = selectors.DefaultSelector()
    last_tick = last_misc = 0.0
    tick_s = spec["tick_s"]
    while not done.is_set():
        now = time.monotonic()
        owners = {}
        for c in cells:
            client = c.link.link.client
            sock = client.socket()
            if sock is None:
                if now >= c.retry_at:
                    try:
                        client.reconnect()
                        c.backoff_s = 1.0
                    except OSError:
                        c.retry_at, c.backoff_s = now + c.backoff_s, min(8.0, c.backoff_s * 2)
                        continue
                    sock = client.socket()
                if sock is None:
                    continue
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if client.want_write() else 0)
            selector.register(sock, events, c)
            owners[sock] = c
        for key, mask in selector.select(timeout=0.05):
            client = key.data.link.link.client
            if mask & selectors.EVENT_READ:
                client.loop_read()
            if mask & selectors.EVENT_WRITE and client.socket() is not None:
                client.loop_write()
        for sock in owners:
            selector.unregister(sock)
        if now - last_misc >= 1.0:
            last_misc = now
            for c in cells:
                c.link.link.client.loop_misc()
        if now - last_tick >= tick_s:
            last_tick = now
            for c in cells:
                if generate.is_set() and now >= c.next_event:
                    c.next_event = now + c.every_s
                    c.event()
                c.link.step()


def worker(spec_file: str, index: int) -> int:
    """Run this worker's share of the cells; `stop` on stdin ends the events, then the queues
    are drained and one JSON line says what each cell stored."""
    spec = json.loads(Path(spec_file).read_text())
    mine = [tuple(c) for c in spec["cells"][index::spec["workers"]]]
    cells = [_make_cell(spec, site, name, (i * 0.618) % 1.0)
             for i, (site, name) in enumerate(mine)]
    generate, done = threading.Event(), threading.Event()
    generate.set()
    loop = threading.Thread(target=_drive, args=(cells, spec, generate, done), daemon=True)
    loop.start()
    deadline = time.monotonic() + 120
    while not all(c.link.link.connected.is_set() for c in cells):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "cells did not connect"}), flush=True)
            return 1
        time.sleep(0.2)
    print("ready", flush=True)
    for line in sys.stdin:
        if line.strip() == "stop":
            break
    generate.clear()
    deadline = time.monotonic() + spec["drain_s"]
    while time.monotonic() < deadline:
        if all(sum(c.link.outbox.depth().values()) == 0 and c.link.link.pending() == 0
               for c in cells):
            break
        time.sleep(0.5)
    queued = sum(sum(c.link.outbox.depth().values()) for c in cells)
    sent = {f"{site}/{name}": [e["id"] for e in c.store.events(limit=100_000)]
            for (site, name), c in zip(mine, cells, strict=True)}
    counters: dict[str, int] = {}
    for c in cells:
        for k, v in c.link.counters().items():
            counters[k] = counters.get(k, 0) + v
    done.set()
    loop.join(timeout=10)
    print(json.dumps({"sent": sent, "queued": queued, "counters": counters}), flush=True)
    return 0


# -- the conductor ----------------------------------------------------------------------------
def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


class Page:
    """The fleet page process."""

    def __init__(self, config: Path, log: Path) -> None:
        self.config, self.log = config, log
        self.proc: subprocess.Popen[str] | None = None
        self.url = ""

    def start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "appliance.cli", "fleet", "--config",
                                      str(self.config), "--port", "0"], cwd=REPO, text=True,
                                     stdout=subprocess.PIPE, stderr=self.log.open("a"))
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("fleet page: "):
                self.url = line.split(": ", 1)[1].strip().rstrip("/")
                return
        raise RuntimeError(f"the fleet page did not start: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        assert self.proc is not None
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait()


@dataclass
class Sampler:
    """Polls /cells the way the page does (a page of 50, the pages in turn) and the RSS."""

    page: Page
    broker_pid: Any
    latencies_ms: list[float] = field(default_factory=list)
    failures: int = 0
    page_rss_mb: float = 0.0
    broker_rss_mb: float = 0.0
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        offset, total = 0, 1
        with httpx.Client(timeout=10, trust_env=False) as http:
            while not self.stop.wait(0.25):
                if self.page.proc is not None:
                    self.page_rss_mb = max(self.page_rss_mb, _rss_mb(self.page.proc.pid))
                self.broker_rss_mb = max(self.broker_rss_mb, _rss_mb(self.broker_pid()))
                start = time.perf_counter()
                try:
                    body = http.get(f"{self.page.url}/cells",
                                    params={"offset": offset, "limit": 50}).json()
                except (httpx.HTTPError, ValueError):
                    self.failures += 1  # the page is down (killed on purpose)
                    continue
                self.latencies_ms.append((time.perf_counter() - start) * 1000)
                total = max(1, int(body.get("total", 1)))
                offset = (offset + 50) % total


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def _shown(url: str, cells: list[tuple[str, str]]) -> tuple[dict[str, list[int]], int]:
    """Each cell's event ids as the page keeps them, and the page's count of repeats dropped."""
    shown: dict[str, list[int]] = {}
    with httpx.Client(timeout=30, trust_env=False) as http:
        for site, name in cells:
            r = http.get(f"{url}/cells/{site}/{name}/events", params={"limit": 10_000})
            events = r.json()["events"] if r.status_code == 200 else []
            shown[f"{site}/{name}"] = [e["id"] for e in events if e.get("type") == "event"
                                       and isinstance(e.get("id"), int)]
        dropped = int(http.get(f"{url}/health").json().get("duplicates", 0))
    return shown, dropped


def conduct(count: int, seconds: float, workers: int, out: Path) -> int:
    from tests.fleet.broker import Broker

    say = print
    cells = _cells(count)
    t0 = time.monotonic()
    broker = Broker(out / "broker", cells)
    say(f"fleet load: {count} cell certificates and the broker's config in "
        f"{time.monotonic() - t0:.1f} s")
    broker.start()
    page_cfg = out / "fleet.yaml"
    office = broker.settings("office").tls
    page_cfg.write_text(json.dumps({
        "broker": {"host": "127.0.0.1", "port": broker.port, "reconnect_min_s": 1,
                   "reconnect_max_s": 2, "tls": {"ca_file": str(office.ca_file),
                                                 "cert_file": str(office.cert_file),
                                                 "key_file": str(office.key_file)}},
        "history_file": str(out / "fleet.db"), "events_kept": 20}))
    page = Page(page_cfg, out / "fleet.log")
    page.start()
    spec = out / "spec.json"
    spec.write_text(json.dumps({"root": str(broker.root), "port": broker.port,
                                "cells": cells, "workers": workers, "tick_s": 1.0,
                                "event_every_s": 10.0, "drain_s": 120}))
    procs = [subprocess.Popen([sys.executable, "-m", "tests.bench.fleet_load", "--worker",
                               str(spec), str(i)], cwd=REPO, text=True, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=(out / f"worker{i}.log").open("w"))
             for i in range(workers)]
    for i, p in enumerate(procs):
        assert p.stdout is not None
        line = p.stdout.readline().strip()
        if line != "ready":
            raise RuntimeError(f"worker {i}: {line or (out / f'worker{i}.log').read_text()[-2000:]}")
    say(f"fleet load: {count} cells connected in {time.monotonic() - t0:.1f} s "
        f"({workers} worker processes)")
    sampler = Sampler(page, lambda: broker.proc.pid if broker.proc else 0)
    threading.Thread(target=sampler.run, daemon=True).start()
    time.sleep(seconds * 0.3)
    say("fleet load: broker stopped (SIGTERM, as systemctl restart does) for 5 s")
    broker.stop()
    time.sleep(5)
    broker.start()
    time.sleep(seconds * 0.3)
    say("fleet load: fleet page SIGKILLed for 5 s")
    page.kill()
    time.sleep(5)
    page.start()
    time.sleep(seconds * 0.4)
    results = []
    for p in procs:
        assert p.stdin is not None and p.stdout is not None
        p.stdin.write("stop\n")
        p.stdin.flush()
    for p in procs:
        assert p.stdout is not None
        results.append(json.loads(p.stdout.readline()))
        p.wait(timeout=60)
    sent = {k: v for r in results for k, v in r["sent"].items()}
    expected = sum(len(v) for v in sent.values())
    drained = time.monotonic()
    with httpx.Client(timeout=30, trust_env=False) as http:
        while time.monotonic() < drained + 180:  # the page takes the last of its session
            if int(http.get(f"{page.url}/health").json().get("events", 0)) >= expected:
                break
            time.sleep(1)
    caught_up = time.monotonic() - drained
    sampler.stop.set()
    shown, dropped = _shown(page.url, cells)
    say(f"fleet load: the page had taken {expected} events {caught_up:.0f} s after the cells' "
        "queues were empty")
    lost = sum(len(set(v) - set(shown.get(k, []))) for k, v in sent.items())
    dup_shown = sum(len(v) - len(set(v)) for v in shown.values())
    counters: dict[str, int] = {}
    for r in results:
        for k, v in r["counters"].items():
            counters[k] = counters.get(k, 0) + v
    say(f"fleet load: messages sent {counters.get('sent', 0)}, acknowledged "
        f"{counters.get('acked', 0)}, refused {counters.get('refused', 0)}, still queued "
        f"{sum(r['queued'] for r in results)}; events stored {expected}, shown "
        f"{sum(len(set(v)) for v in shown.values())}, repeats dropped by the page {dropped}")
    say(f"fleet load: page /cells p95 {_quantile(sampler.latencies_ms, 0.95):.1f} ms, median "
        f"{_quantile(sampler.latencies_ms, 0.5):.1f} ms over "
        f"{len(sampler.latencies_ms)} requests ({sampler.failures} failed while it was down); "
        f"page RSS max {sampler.page_rss_mb:.0f} MB, broker RSS max {sampler.broker_rss_mb:.0f} MB"
        f"; machine load average {os.getloadavg()[1]:.1f} on {os.cpu_count()} cores")
    page.kill()
    broker.stop()
    say(f"fleet load: {count} cells, {expected} sent, {lost} lost, {dup_shown} duplicates shown")
    return 0 if lost == 0 and dup_shown == 0 else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=1000)
    parser.add_argument("--seconds", type=float, default=120)
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--keep", type=Path, help="work folder to keep (default: a temp one)")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker(args.worker[0], int(args.worker[1]))
    if args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
        return conduct(args.cells, args.seconds, args.workers, args.keep)
    with tempfile.TemporaryDirectory(prefix="fleet-load-") as tmp:
        return conduct(args.cells, args.seconds, args.workers, Path(tmp))


if __name__ == "__main__":
    raise SystemExit(main())
