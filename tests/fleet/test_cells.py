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


def _cell_config(tmp: Path, broker: Broker, site: str, cell: str) -> Path:
    cfg = tmp / f"{site}.{cell}.yaml"
    cfg.write_text(f"""
site_name: {site}
design: {REPO / 'configs/designs/reference-frame.dxf'}
camera: {{type: sim, setting: indoor, clutter: false, people: false, seed: 1}}
service:
  loop_hz: 10
  store: {tmp / (site + cell + '.db')}
  usb: {{enabled: false}}
  updates: {{keys_dir: {tmp / 'keys'}}}
  sim_crew: {{enabled: true, install_every: 1, confirm_share: 0.5}}
fleet:
  enabled: true
  cell: {cell}
  tick_s: 0.1
  state_every_s: 0.5
  queue_telemetry_max: 20
  broker: {{host: 127.0.0.1, port: {broker.port}, keepalive_s: 2, reconnect_min_s: 1,
            reconnect_max_s: 1, tls: {_tls(broker, site + '.' + cell)}}}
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


def _cell(tmp: Path, broker: Broker, site: str, cell: str) -> Process:
    creds = tmp / "creds"
    creds.mkdir(exist_ok=True)
    (creds / "framewright-token").write_text(TOKEN)
    return Process(["run", "--config", str(_cell_config(tmp, broker, site, cell)), "--port", "0",
                    "--quiet"], "status page: ", tmp / f"{cell}-{time.monotonic_ns()}.log",
                   {"CREDENTIALS_DIRECTORY": str(creds)})


@pytest.fixture(scope="module")
def office_keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The office's signing key; its public half is what the cells trust."""
    from appliance.cli import main

    folder = tmp_path_factory.mktemp("cells")
    assert main(["bundle", "keygen", "--out", str(folder / "keys")]) == 0
    return folder


@pytest.fixture(scope="module")
def fleet_page(office_keys: Path, broker: Broker) -> Iterator[Process]:
    tmp_path = office_keys
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(f"""
client_id: fleet-view-{time.monotonic_ns()}
events_kept: 1000
history_file: {tmp_path / 'fleet.db'}
broker: {{host: 127.0.0.1, port: {broker.port}, reconnect_min_s: 1, reconnect_max_s: 1,
          tls: {_tls(broker, 'office')}}}
""")
    view = Process(["fleet", "--config", str(cfg), "--port", "0"], "fleet page: ",
                   tmp_path / "fleet.log", {})
    yield view
    view.kill()


def _cells(view: Process, site: str = "siteA") -> dict[str, dict]:
    return {c["cell"]: c for c in view.http.get("/cells", params={"events": 1000}).json()["cells"] if c["site"] == site}


@pytest.fixture(scope="module")
def two_cells(office_keys: Path, broker: Broker, fleet_page: Process) -> Iterator[list[Process]]:
    cells = [_cell(office_keys, broker, "siteA", "cell1"),
             _cell(office_keys, broker, "siteA", "cell2")]
    yield cells
    for c in cells:
        c.kill()


def test_two_cells_show_live_progress_on_the_fleet_page(two_cells: list[Process],
                                                        fleet_page: Process) -> None:
    cells = two_cells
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
    metrics = cells[0].http.get("/metrics").text
    assert "framewright_fleet_connected 1.0" in metrics
    assert 'framewright_fleet_queue{kind="event"}' in metrics
    sent = [ln for ln in metrics.splitlines() if ln.startswith("framewright_fleet_acked_total")]
    assert sent and float(sent[0].split()[-1]) > 0


def _offer(office_keys: Path, fleet_page: Process, bundle: bytes, cell: str) -> None:
    from appliance.cli import main

    path = office_keys / f"offer-{time.monotonic_ns()}.fwb"
    path.write_bytes(bundle)
    assert main(["fleet", "offer", str(path), "--cell", f"siteA/{cell}",
                 "--config", str(office_keys / "fleet.yaml")]) == 0


def _entries(cell: Process) -> list[dict]:
    return cell.http.get("/v1/updates").json()["entries"]


def test_a_signed_design_offered_over_mqtt_is_pending_on_its_cell_only(
        office_keys: Path, two_cells: list[Process], fleet_page: Process) -> None:
    from cryptography.hazmat.primitives.serialization import load_pem_private_key

    from appliance.updates import pack
    from appliance.updates.bundle import Target

    key = load_pem_private_key((office_keys / "keys/office.key").read_bytes(), None)
    dxf = (REPO / "configs/designs/reference-frame.dxf").read_bytes()
    files = [("wall.dxf", "design", dxf)]
    cell1, cell2 = two_cells
    _offer(office_keys, fleet_page, pack(key, "design", "7", Target(site="siteA"), files), "cell1")
    wait_for(lambda: any(e["status"] == "pending" and e["origin"].startswith("mqtt:")
                         for e in _entries(cell1)), 60, "a pending design on cell1")
    assert not any(e["origin"].startswith("mqtt:") for e in _entries(cell2))
    for bad, reason in ((pack(None, "design", "8", Target(site="siteA"), files), "unsigned"),
                        (pack(key, "design", "9", Target(site="siteB"), files), "site")):
        _offer(office_keys, fleet_page, bad, "cell1")
        wait_for(lambda reason=reason: any(e["status"] == "refused" and reason in (e["problem"] or "")
                             for e in _entries(cell1)), 30, f"the {reason} bundle refused")
    events = cell1.http.get("/events", params={"once": True}).text
    assert "unsigned" in events
    assert not any(e["status"] == "refused" for e in _entries(cell2))


def test_cells_killed_go_offline_by_their_last_will(two_cells: list[Process],
                                                    fleet_page: Process) -> None:
    for c in two_cells:
        c.kill()
    wait_for(lambda: not any(c["online"] for c in _cells(fleet_page).values()), 15,
             "both cells offline (last will) after SIGKILL")


def test_a_cell_killed_with_a_queue_waiting_loses_nothing_it_acknowledged(
        tmp_path: Path, broker: Broker, fleet_page: Process) -> None:
    cell = _cell(tmp_path, broker, "siteB", "cell1")
    try:
        wait_for(lambda: "cell1" in _cells(fleet_page, "siteB"), 30, "the cell")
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
        def queued() -> bool:  # every confirmation, and the newest telemetry of its topics
            queue = cell.http.get("/health").json()["fleet"]["queue"]
            return queue["event"] >= 5 and queue["telemetry"] >= 2
        wait_for(queued, 30, "the confirmations and telemetry queued")
    finally:
        cell.kill()
        if broker.proc is None:
            broker.start()
    again = _cell(tmp_path, broker, "siteB", "cell1")
    try:
        def arrived() -> list[str]:
            events = _cells(fleet_page, "siteB").get("cell1", {}).get("events", [])
            return sorted(e["request_id"] for e in events if e.get("type") == "confirmation"
                          and str(e.get("request_id", "")).startswith("fleet-kill-"))
        wait_for(lambda: arrived() == acknowledged, 30, "every acknowledged confirmation")
        assert _cells(fleet_page, "siteB")["cell1"]["out_of_order"] == 0
    finally:
        again.kill()
