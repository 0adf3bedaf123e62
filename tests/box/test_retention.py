"""Kind to flash: the cycle marker is throttled, old history is pruned, the audit trail kept."""

from __future__ import annotations

import time

from appliance.state.store import Store


def test_the_cycle_marker_is_written_at_most_every_few_seconds(tmp_path):
    now = [0.0]
    store = Store(tmp_path / "fw.db", mark_every_s=5.0, clock=lambda: now[0])
    written = []
    for cycle in range(1, 41):  # 20 s at 2 Hz
        written.append(store.mark_cycle(cycle))
        now[0] += 0.5
    assert sum(written) == 4  # at 0, 5, 10, 15 s
    assert store.mark_cycle(41, force=True)  # the exact resume point at a clean stop
    assert store.resume().cycle == 0  # no design yet: the marker alone is no resume point
    store.add_design({"frame_id": "f"}, "test")
    assert store.resume().cycle == 41


def test_pruning_keeps_the_window_the_resume_point_and_the_audit_trail(tmp_path):
    store = Store(tmp_path / "fw.db")
    version = store.add_design({"frame_id": "f"}, "test")
    for cycle in range(10):
        store.add_state(cycle, [f"stud_{cycle}"], {}, version)
        store.add_plan(cycle, {"t": cycle}, version)
        store.add_event("replan", "info", f"replan {cycle}")
    store.add_event("design", "info", "design stored")
    store.add_event("update", "info", "update accepted")
    store.add_confirmation("tap-00000001", "stud_1", "installed", "crew", version)
    old = time.time() - 40 * 86400
    store._db.execute("UPDATE states SET created = ? WHERE cycle < 8", (old,))
    store._db.execute("UPDATE plans SET created = ?", (old,))
    store._db.execute("UPDATE events SET created = ?", (old,))
    store._db.execute("UPDATE confirmations SET created = ?", (old,))
    deleted = store.prune(time.time() - 14 * 86400)
    assert deleted == {"states": 8, "plans": 9, "events": 10}
    assert store.count("states") == 2 and store.count("plans") == 1  # the latest plan stays
    assert [e["kind"] for e in store.events()] == ["design", "update"]
    assert store.count("confirmations") == 1
    found = store.resume()
    assert found.installed == ["stud_9"] and found.plan == {"t": 9}
    assert store.prune(time.time()) == {"states": 1, "plans": 0, "events": 0}
