"""Two appliance processes as two cells, the fleet page, and a real Mosquitto between them:
both cells show live progress; a cell killed with a full queue during an outage loses none of
the confirmations it acknowledged."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.conftest import REPO
from tests.fleet.broker import Broker
from tests.fleet.test_link import wait_for

TOKEN = "fleet-test-token-0123456789abcdef"


def _tls(broker: Broker, who: str) -> str:
    s = broker.settings(who).tls
    return f"{{ca_file: {s.ca_file}, cert_file: {s.cert_file}, key_file: {s.key_file}}}"


def _cell_config(tmp: Path, broker: Broker, cell: str) -> Path:
    cfg = tmp / f"{cell}.yaml"
    cfg.write_text(f"""
site_name: siteA
design: {REPO / 'configs/designs/reference-frame.dxf'}
camera: {{type: sim, setting: indoor, clutter: false, people: false, seed: 1}}
service:
  loop_hz: 10
  store: {tmp / (cell + '.db')}
  usb: {{enabled: false}}
  sim_crew: {{enabled: true, install_every: 1, confirm_share: 0.5}}
fleet:
  enabled: true
  cell: {cell}
  tick_s: 0.1
  state_every_s: 0.5
  queue_telemetry_max: 20
  broker: {{host: 127.0.0.1, port: {broker.port}, keepalive_s: 2, reconnect_min_s: 1,
            reconnect_max_s: 1, tls: {_tls(broker, 'siteA.' + cell)}}}
""")
    return cfg


class Process:
    """A framewright process whose first matching stdout line gives its URL."""

    def __init__(self, args: list[str], marker: str, log: Path, env: dict[str, str]) -> None:
        self.log = log
        self.proc = subprocess.Popen([sys.executable, "-m", "appliance.cli", *args], cwd=REPO,
                                     env={**os.environ, **env}, stdout=subprocess.PIPE,
                                     stderr=log.open("w"), text=True)
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith(marker):
                self.url = line.split(": ", 1)[1].strip()
                break
        else:
            raise AssertionError(f"{args[0]} did not start: {log.read_text()[-2000:]}")
        self.http = httpx.Client(base_url=self.url, timeout=30, trust_env=False)

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)
        self.http.close()


def _cell(tmp: Path, broker: Broker, cell: str) -> Process:
    creds = tmp / "creds"
    creds.mkdir(exist_ok=True)
    (creds / "framewright-token").write_text(TOKEN)
    return Process(["run", "--config", str(_cell_config(tmp, broker, cell)), "--port", "0",
                    "--quiet"], "status page: ", tmp / f"{cell}-{time.monotonic_ns()}.log",
                   {"CREDENTIALS_DIRECTORY": str(creds)})


@pytest.fixture()
def fleet_page(tmp_path: Path, broker: Broker) -> Iterator[Process]:
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(f"""
client_id: fleet-view-{time.monotonic_ns()}
events_kept: 1000
broker: {{host: 127.0.0.1, port: {broker.port}, reconnect_min_s: 1, reconnect_max_s: 1,
          tls: {_tls(broker, 'office')}}}
""")
    view = Process(["fleet", "--config", str(cfg), "--port", "0"], "fleet page: ",
                   tmp_path / "fleet.log", {})
    yield view
    view.kill()


def _cells(view: Process) -> dict[str, dict]:
    return {c["cell"]: c for c in view.http.get("/cells").json()["cells"]}


def test_two_cells_show_live_progress_on_the_fleet_page(tmp_path: Path, broker: Broker,
                                                        fleet_page: Process) -> None:
    cells = [_cell(tmp_path, broker, "cell1"), _cell(tmp_path, broker, "cell2")]
    try:
        wait_for(lambda: {"cell1", "cell2"} <= set(_cells(fleet_page)), 30, "both cells")
        first = {k: v["installed"] or 0 for k, v in _cells(fleet_page).items()}
        wait_for(lambda: all((_cells(fleet_page)[c]["installed"] or 0) > first[c]
                             for c in ("cell1", "cell2")), 30, "progress on both cells")
        shown = _cells(fleet_page)
        assert all(shown[c]["online"] and shown[c]["design"] for c in ("cell1", "cell2"))
        assert shown["cell1"]["total"] == 27
        health = cells[0].http.get("/health").json()["fleet"]
        assert health["connected"] and health["topic"] == "framewright/siteA/cell1"
        page = fleet_page.http.get("/")
        assert page.status_code == 200 and "fleet.js" in page.text
    finally:
        for c in cells:
            c.kill()
    wait_for(lambda: not any(c["online"] for c in _cells(fleet_page).values()), 15,
             "both cells offline (last will) after SIGKILL")


def test_a_cell_killed_with_a_full_queue_loses_nothing_it_acknowledged(
        tmp_path: Path, broker: Broker, fleet_page: Process) -> None:
    cell = _cell(tmp_path, broker, "cell1")
    try:
        wait_for(lambda: "cell1" in _cells(fleet_page), 30, "the cell")
        broker.stop()
        wait_for(lambda: not cell.http.get("/health").json()["fleet"]["connected"], 15,
                 "the cell to see the outage")
        acknowledged = []
        for i, cid in enumerate(["stud_1", "stud_2", "stud_3", "stud_4", "stud_5"]):
            r = cell.http.post("/confirm", headers={"Authorization": f"Bearer {TOKEN}"},
                               json={"component_id": cid, "action": "installed",
                                     "request_id": f"fleet-kill-{i}"})
            assert r.status_code == 200
            acknowledged.append(f"fleet-kill-{i}")
        wait_for(lambda: cell.http.get("/health").json()["fleet"]["queue"]["telemetry"] >= 20,
                 30, "a full telemetry queue")
    finally:
        cell.kill()
        if broker.proc is None:
            broker.start()
    again = _cell(tmp_path, broker, "cell1")
    try:
        def arrived() -> list[str]:
            events = _cells(fleet_page).get("cell1", {}).get("events", [])
            return sorted(e["request_id"] for e in events if e.get("type") == "confirmation"
                          and str(e.get("request_id", "")).startswith("fleet-kill-"))
        wait_for(lambda: arrived() == acknowledged, 30, "every acknowledged confirmation")
        assert _cells(fleet_page)["cell1"]["out_of_order"] == 0
    finally:
        again.kill()
