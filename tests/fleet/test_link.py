"""The cell's link against a real Mosquitto: TLS with client certificates, the shipped ACL,
an outage during which every event is queued and later delivered exactly once, in order."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from appliance.fleet.board import Board
from appliance.fleet.cell import CellLink
from appliance.fleet.link import MqttLink
from appliance.fleet.reporter import CellSource
from appliance.fleet.settings import FleetSettings
from appliance.state.store import Store
from tests.fleet.broker import Broker

#: the Done-when outage is a minute (`make fleet-soak`); the default run keeps it short
OUTAGE_S = float(os.environ.get("FLEET_OUTAGE_S", "3"))


def wait_for(check: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _source(installed: list[str]) -> CellSource:
    return CellSource(status=lambda: {"site": "A", "design": "wall", "health": "ok",
                                      "installed": list(installed), "components": ["a", "b"]},
                      state=lambda: {"installed": list(installed), "uninstalled": []},
                      plan=lambda: {"plan": None}, metrics=lambda: {"cycles": 1})


@pytest.fixture()
def office(broker: Broker) -> Iterator[Board]:
    board = Board(events_kept=10_000)
    link = MqttLink(broker.settings("office"), f"office-{time.monotonic_ns()}",
                    ("framewright/+/+/#",), board.on_message, session_expiry_s=3600)
    link.start()
    link.wait_connected(10)
    yield board
    link.stop()


def _cell_link(broker: Broker, tmp_path: Path, site: str, cell: str) -> tuple[CellLink, Store]:
    store = Store(tmp_path / f"{cell}.db")
    settings = FleetSettings(enabled=True, site=site, cell=cell, broker=broker.settings(
        f"{site}.{cell}"), tick_s=0.05, state_every_s=0)
    link = CellLink(settings, site, store.path, _source(["a"]))
    return link, store


def _events(board: Board, site: str, cell: str) -> list[str]:
    found = board.cells.get((site, cell))
    return [e["message"] for e in found.events if e.get("type") == "event"] if found else []


def test_a_cell_reports_status_state_and_events_over_tls(broker: Broker, office: Board,
                                                         tmp_path: Path) -> None:
    link, store = _cell_link(broker, tmp_path, "siteA", "cell1")
    link.start()
    try:
        store.add_event("design", "info", "design stored", {})
        wait_for(lambda: _events(office, "siteA", "cell1") == ["design stored"], 10, "the event")
        cell = office.snapshot()[0]
        assert cell["online"] and cell["design"] == "wall" and cell["installed"] == 1
        assert link.health()["connected"]
        wait_for(lambda: link.health()["queued"] == 0, 10, "an empty queue")
    finally:
        link.stop()
        store.close()
    wait_for(lambda: not office.cells[("siteA", "cell1")].online, 10, "the goodbye")


def test_an_outage_loses_nothing_and_repeats_nothing(broker: Broker, office: Board,
                                                     tmp_path: Path) -> None:
    """The broker stops; the cell keeps storing events; after the restart every event arrives
    exactly once and in order (repeats are recognised by msg_id and counted, not shown)."""
    link, store = _cell_link(broker, tmp_path, "siteA", "cell2")
    link.start()
    sent: list[str] = []
    try:
        for i in range(5):
            sent.append(f"before {i}")
            store.add_event("test", "info", sent[-1], {})
        wait_for(lambda: len(_events(office, "siteA", "cell2")) == 5, 10, "events before")
        broker.stop()
        wait_for(lambda: not link.link.connected.is_set(), 10, "the cell to see the outage")
        end = time.monotonic() + OUTAGE_S
        i = 0
        while time.monotonic() < end:
            sent.append(f"during {i}")
            store.add_event("test", "info", sent[-1], {})
            i += 1
            time.sleep(0.05)
        assert link.health()["queue"]["event"] >= i - 1  # waiting in the store
        broker.start()
        wait_for(lambda: len(_events(office, "siteA", "cell2")) >= len(sent), 30 + OUTAGE_S,
                 "every event after the outage")
        time.sleep(0.3)
        assert _events(office, "siteA", "cell2") == sent
        assert office.cells[("siteA", "cell2")].out_of_order == 0
        wait_for(lambda: link.health()["queued"] == 0, 10, "an empty queue")
    finally:
        if broker.proc is None:
            broker.start()
        link.stop()
        store.close()


def test_a_cell_cannot_write_another_cells_topics(broker: Broker, office: Board) -> None:
    acked: list[str] = []
    cell = MqttLink(broker.settings("siteA.cell1"), "acl-probe")
    cell.start()
    cell.wait_connected(10)
    try:
        cell.publish("framewright/siteA/cell2/state", b'{"forged": 1}', on_ack=lambda: acked.append("x"))
        cell.publish("framewright/siteB/cell1/designs/offered", b"x", on_ack=lambda: acked.append("y"))
        cell.publish("framewright/siteA/cell1/metrics", b"{}", on_ack=lambda: acked.append("own"))
        wait_for(lambda: "own" in acked, 10, "the cell's own publish")
        time.sleep(0.3)
        assert acked == ["own"]  # the broker refused the others (PUBACK 0x87)
        forged = office.cells.get(("siteA", "cell2"))
        assert forged is None or all(not e.get("forged") for e in forged.events)
        assert office.cells[("siteA", "cell1")].received >= 1
    finally:
        cell.stop()


def test_the_shipped_acl_example_is_what_the_generator_writes(repo_root: Path) -> None:
    from appliance.fleet.broker import acl_text

    shipped = (repo_root / "image-build/mosquitto/acl.example").read_text()
    assert shipped.strip() == acl_text([("plant1", "table1"), ("plant1", "table2")]).strip()
