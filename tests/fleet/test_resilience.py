"""Links that never die silently, against the real Mosquitto: a malformed message, an SQLite
error while recording an acknowledgement, a publish the broker refuses, an exception in the
cell's fleet thread and a crash while an offer is handled each leave the link alive, lose
nothing and say so."""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from appliance.fleet.board import Board
from appliance.fleet.cell import CellLink
from appliance.fleet.link import Drainer, MqttLink
from appliance.fleet.outbox import Outbox
from appliance.fleet.reporter import CellSource
from appliance.fleet.settings import FleetSettings
from appliance.fleet.topics import envelope
from appliance.fleet.view import create_fleet_app
from appliance.service.runner import start_http
from tests.fleet.broker import Broker
from tests.fleet.test_link import wait_for

EVENTS = "framewright/siteA/cell1/events"


@pytest.fixture()
def page(broker: Broker) -> Iterator[tuple[Board, MqttLink]]:
    board = Board(events_kept=1000)
    link = MqttLink(broker.settings("office"), "x", ("framewright/+/+/#",), board.on_message)
    link.start()
    link.wait_connected(10)
    yield board, link
    link.stop()


@pytest.fixture()
def cell(broker: Broker, tmp_path: Path) -> Iterator[tuple[Outbox, MqttLink]]:
    outbox = Outbox(tmp_path / "cell.db")
    link = MqttLink(broker.settings("siteA.cell1"), "x")
    link.start()
    link.wait_connected(10)
    yield outbox, link
    link.stop()
    outbox.close()


def _event(n: int) -> tuple[str, str, bool, dict[str, object]]:
    return (EVENTS, "event", False, envelope("event", "siteA", "cell1", {"message": f"e{n}"}))


def _shown(board: Board) -> list[str]:
    found = board.cells.get(("siteA", "cell1"))
    return [str(e.get("message")) for e in found.events] if found else []


def test_a_malformed_message_is_dropped_and_the_page_keeps_serving_and_says_so(
        page: tuple[Board, MqttLink], cell: tuple[Outbox, MqttLink]) -> None:
    board, link = page
    _outbox, sender = cell
    http = start_http(create_fleet_app(board, link), "127.0.0.1", 0)
    try:
        bad = envelope("state", "siteA", "cell1", {"installed": 5}, "bad-1", 1)
        sender.publish("framewright/siteA/cell1/state", json.dumps(bad).encode())
        good = envelope("event", "siteA", "cell1", {"message": "after"}, "good-2", 2)
        sender.publish(EVENTS, json.dumps(good).encode())
        wait_for(lambda: _shown(board) == ["after"], 10, "the message after the malformed one")
        health = httpx.get(f"{http.url}health", trust_env=False).json()
        assert health["broker_connected"] and health["callback_errors"] == 1
        assert health["malformed"] == 1 and "MalformedError" in health["last_callback_error"]
        assert httpx.get(f"{http.url}cells", trust_env=False).json()["total"] >= 1
    finally:
        http.stop()


def test_an_sqlite_error_while_recording_an_ack_keeps_the_link_and_loses_nothing(
        page: tuple[Board, MqttLink], cell: tuple[Outbox, MqttLink]) -> None:
    board, _link = page
    outbox, link = cell
    drainer = Drainer(outbox, link)
    outbox._db.execute("PRAGMA busy_timeout = 20")
    blocker = sqlite3.connect(str(outbox.path), isolation_level=None)
    outbox.put([_event(i) for i in range(3)])
    blocker.execute("BEGIN EXCLUSIVE")  # another writer holds the database: DELETE fails
    try:
        drainer.drain()
        wait_for(lambda: drainer.acked == 3 and drainer.ack_errors >= 1, 10, "acks not recorded")
        assert drainer.unrecorded() == 3 and outbox.depth()["event"] == 3
        assert link.callback_errors == 0 and link.connected.is_set()
        assert drainer.drain() == 0  # acknowledged rows are not sent again
    finally:
        blocker.execute("ROLLBACK")
        blocker.close()
    outbox.put([_event(3)])
    assert drainer.wait_empty(10)
    assert drainer.unrecorded() == 0 and drainer.health()["ack_errors"] >= 1
    wait_for(lambda: _shown(board) == ["e0", "e1", "e2", "e3"], 10, "each event once")


def test_a_refused_publish_keeps_its_row_raises_an_attention_and_is_resent_in_order(
        broker: Broker, page: tuple[Board, MqttLink], cell: tuple[Outbox, MqttLink]) -> None:
    board, _link = page
    outbox, link = cell
    attentions: list[tuple[int, int]] = []
    drainer = Drainer(outbox, link, on_refused=lambda seq, code: attentions.append((seq, code)),
                      retry_min_s=0.2, retry_max_s=0.4)
    broker.write_acl(broker.cells, drop=f"topic write {EVENTS}")
    broker.reload()
    try:
        outbox.put([_event(i) for i in range(3)])
        drainer.drain()
        wait_for(lambda: drainer.refused >= 3, 10, "the broker's refusals")
        assert attentions[0][1] == 0x87 and len(attentions) == 1  # one attention per streak
        assert outbox.depth()["event"] == 3 and link.connected.is_set()
        assert drainer.health()["retrying"]
    finally:
        broker.write_acl(broker.cells)
        broker.reload()
    outbox.put([_event(3)])
    assert drainer.wait_empty(10)
    wait_for(lambda: _shown(board) == ["e0", "e1", "e2", "e3"], 10, "every event, in order")
    assert not drainer.health()["retrying"]


def _settings(broker: Broker, **kw: object) -> FleetSettings:
    return FleetSettings(enabled=True, site="siteA", cell="cell1", tick_s=0.02,
                         broker=broker.settings("siteA.cell1"), **kw)


def test_the_cell_thread_survives_an_error_that_is_not_a_fleet_error(
        broker: Broker, page: tuple[Board, MqttLink], tmp_path: Path) -> None:
    board, _link = page
    calls = []

    def status() -> dict[str, object]:
        calls.append(1)
        if len(calls) <= 2:
            raise KeyError("a loop document half written")
        return {"health": "ok"}
    source = CellSource(status=status, state=lambda: None, plan=lambda: {},
                        metrics=lambda: {})
    link = CellLink(_settings(broker), "siteA", tmp_path / "c.db", source)
    link.start()
    try:
        wait_for(lambda: board.cells.get(("siteA", "cell1")) is not None
                 and board.cells[("siteA", "cell1")].status.get("health") == "ok", 20,
                 "the status after the errors")
        health = link.health()
        assert health["thread_alive"] and health["thread_errors"] == 2
        assert "KeyError" in health["last_thread_error"]
        assert board.cells[("siteA", "cell1")].online  # the birth
    finally:
        link.stop()
    wait_for(lambda: not board.cells[("siteA", "cell1")].online, 10, "the goodbye")


def test_an_offer_is_taken_again_after_a_crash_while_it_was_handled_then_cleared(
        broker: Broker, tmp_path: Path) -> None:
    office = MqttLink(broker.settings("offer"), "x")
    office.start()
    office.wait_connected(10)
    acked: list[int] = []
    office.publish("framewright/siteA/cell1/designs/offered", b"bundle", retain=True,
                   on_ack=lambda: acked.append(1))
    wait_for(lambda: bool(acked), 10, "the offer on the broker")
    office.stop()
    source = CellSource(status=lambda: {}, state=lambda: None, plan=lambda: {},
                        metrics=lambda: {})
    taken: list[bytes] = []

    def crash(_data: bytes, _origin: str) -> None:
        raise RuntimeError("power cut mid-import")
    first = CellLink(_settings(broker), "siteA", tmp_path / "c.db", source, crash)
    first.start()
    try:
        wait_for(lambda: first.thread_errors >= 1, 10, "the crash")
        assert first.outbox.cursor("offer_sha256") is None and first.offers_cleared == 0
    finally:
        first.stop()
    again = CellLink(_settings(broker), "siteA", tmp_path / "c.db", source,
                     lambda data, _origin: taken.append(data))
    again.start()
    try:
        wait_for(lambda: again.offers_cleared == 1, 10, "the offer taken and cleared")
        assert taken == [b"bundle"] and again.outbox.cursor("offer_sha256")
    finally:
        again.stop()


def test_the_page_keeps_dedup_and_the_picture_across_a_restart(tmp_path: Path) -> None:
    db = tmp_path / "fleet.db"
    board = Board(history=db, history_kept=20)
    link = "framewright/siteA/cell1/link"

    def send(b: Board, topic: str, doc: dict[str, object]) -> None:
        b.on_message(topic, json.dumps(doc).encode(), False)
    birth = envelope("link", "siteA", "cell1", {"online": True, "link_seq": 2, "epoch": "e"})
    send(board, link, birth)
    for i in range(30):
        send(board, EVENTS, envelope("event", "siteA", "cell1", {"message": f"e{i}"}, f"q-{i}", i))
    board.history.close()
    again = Board(history=db, history_kept=20)
    cell = again.cells[("siteA", "cell1")]
    assert cell.online and cell.link_seq == 2 and cell.received == 31
    send(again, EVENTS, envelope("event", "siteA", "cell1", {"message": "e29"}, "q-29", 29))
    assert cell.duplicates == 1 and [e["message"] for e in cell.events][-1] == "e29"
    assert again.history.seen_count() <= 20 + 5  # bounded per cell
    late_will = envelope("link", "siteA", "cell1", {"online": False, "link_seq": 1, "epoch": "e"})
    send(again, link, late_will)
    assert cell.online  # the will of an earlier connection
    send(again, link, {**late_will, "data": {"online": False, "link_seq": 2, "epoch": "e"}})
    assert not cell.online


def test_freshness_is_the_messages_own_time(tmp_path: Path) -> None:
    board = Board(stale_after_s=60)
    doc = envelope("event", "siteA", "cell1", {"message": "old"}, "q-1", 1,
                   created=time.time() - 3600)
    board.on_message("framewright/siteA/cell1/link", json.dumps(envelope(
        "link", "siteA", "cell1", {"online": True, "link_seq": 1, "epoch": "q"})).encode(), True)
    board.cells[("siteA", "cell1")].last_seen = 0
    board.on_message(EVENTS, json.dumps(doc).encode(), False)
    shown = board.snapshot()[0]
    assert shown["stale"] and shown["last_seen_s"] >= 3599
