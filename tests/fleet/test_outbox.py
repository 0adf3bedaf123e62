"""The store-and-forward queue: order, bounds, cursors in one transaction, power cuts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from appliance.fleet.outbox import Outbox
from appliance.state.store import Store


def _doc(n: int) -> dict[str, int]:
    return {"n": n}


def test_messages_come_out_in_the_order_they_went_in(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db")
    box.put([("t/a", "event", False, _doc(i)) for i in range(5)])
    seqs = [m.seq for m in box.peek()]
    assert seqs == sorted(seqs)
    assert [json.loads(m.payload)["n"] for m in box.peek()] == list(range(5))
    box.ack(seqs[0])
    assert [m.seq for m in box.peek()] == seqs[1:]
    assert [m.seq for m in box.peek(after=seqs[2])] == seqs[3:]


def test_each_message_carries_a_dedup_id_stable_across_reopen(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db")
    box.put([("t", "event", False, _doc(1))])
    first = json.loads(box.peek()[0].payload)
    box.close()
    again = Outbox(tmp_path / "s.db")
    assert json.loads(again.peek()[0].payload)["msg_id"] == first["msg_id"]
    assert first["msg_id"] == f"{again.epoch}-{first['seq']}"


def test_only_the_newest_telemetry_of_a_topic_waits_and_events_are_never_dropped(
        tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db", telemetry_max=10)
    for i in range(30):
        box.put([("t/state", "telemetry", False, _doc(i)), ("t/plan", "telemetry", False, _doc(i)),
                 ("t/events", "event", False, _doc(i))])
    assert box.depth() == {"telemetry": 2, "event": 30}
    kept = {m.topic: json.loads(m.payload)["n"] for m in box.peek(limit=1000)
            if m.kind == "telemetry"}
    assert kept == {"t/state": 29, "t/plan": 29}
    assert box.coalesced == 58
    for i in range(20):
        box.put([(f"t/{i}", "telemetry", False, _doc(i))])
    assert box.depth()["telemetry"] == 10 and box.dropped == 12


def _event(i: int) -> dict[str, object]:
    return {"kind": "event", "data": {"id": i, "message": "x" * 400}}


def test_over_its_disk_budget_the_queue_compacts_the_oldest_events_into_one_it_names(
        tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db", budget_bytes=50_000)
    for i in range(1, 301):
        box.put([("t/events", "event", False, _event(i))])
    assert box.bytes <= 50_000
    assert box.bytes == sum(len(m.payload) for m in box.peek(limit=10_000))
    docs = [json.loads(m.payload) for m in box.peek(limit=10_000)]
    summaries = [d for d in docs if d["kind"] == "compacted"]
    assert len(summaries) == 1  # earlier summaries fold into the newest
    kept = [d["data"]["id"] for d in docs if d["kind"] == "event"]
    gone = summaries[0]["data"]
    assert gone["count"] == 300 - len(kept) == box.compacted
    assert gone["first_id"] == 1 and gone["last_id"] == kept[0] - 1
    assert kept == list(range(kept[0], 301))  # the newest events, in order, none lost silently
    box.close()
    assert Outbox(tmp_path / "s.db", budget_bytes=50_000).bytes == box.bytes  # kept on reopen


def test_events_older_than_the_age_budget_are_compacted(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db", max_age_s=3600)
    box.put([("t/events", "event", False, _event(i)) for i in (1, 2)])
    box._db.execute("UPDATE fleet_outbox SET created = created - 7200")
    box.put([("t/events", "event", False, _event(3))])
    docs = [json.loads(m.payload) for m in box.peek()]
    assert [d["kind"] for d in docs] == ["compacted", "event"]  # in the place of the old ones
    assert docs[0]["data"]["count"] == 2 and docs[0]["data"]["last_id"] == 2


def test_the_queue_warns_before_its_budget(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db", budget_bytes=10_000)
    box.put([("t/events", "event", False, _event(i)) for i in range(1, 19)])
    assert box.warn_at <= box.pressure() < 1.0 and box.compacted == 0


def test_cursor_moves_only_with_the_messages(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db")
    box.put([("t", "event", False, _doc(1))], {"events": "7"})
    assert box.cursor("events") == "7"
    assert box.depth()["event"] == 1


_WRITER = """
import sys
from appliance.fleet.outbox import Outbox
from appliance.state.store import Store
store, box = Store(sys.argv[1]), Outbox(sys.argv[1], telemetry_max=50)
i = 0
while True:
    store.add_event("test", "info", f"event {i}", {"i": i})
    box.put([(f"t/state{i % 80}", "telemetry", False, {"i": i})])
    print(i, flush=True)
    i += 1
"""


def test_nothing_acknowledged_before_a_power_cut_is_lost(tmp_path: Path) -> None:
    """A writer SIGKILLed mid-stream: every event it reported stored is there afterwards, and
    the queue (full of telemetry) is intact and still bounded."""
    db = tmp_path / "s.db"
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(db)], stdout=subprocess.PIPE,
                            text=True, cwd=Path(__file__).resolve().parents[2])
    assert proc.stdout is not None
    acknowledged = -1
    for line in proc.stdout:
        acknowledged = int(line)
        if acknowledged >= 120:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    store = Store(db)
    messages = [e["message"] for e in store.events(limit=10_000)]
    assert all(f"event {i}" in messages for i in range(acknowledged + 1))
    box = Outbox(db, telemetry_max=50)
    assert box.depth()["telemetry"] == 50
