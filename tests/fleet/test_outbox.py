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


def test_oldest_telemetry_goes_first_and_events_are_never_dropped(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "s.db", telemetry_max=10)
    for i in range(30):
        box.put([("t/state", "telemetry", False, _doc(i)), ("t/events", "event", False, _doc(i))])
    depth = box.depth()
    assert depth == {"telemetry": 10, "event": 30}
    kept = [json.loads(m.payload)["n"] for m in box.peek(limit=1000) if m.kind == "telemetry"]
    assert kept == list(range(20, 30))
    assert box.dropped == 20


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
    box.put([("t/state", "telemetry", False, {"i": i})])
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
