"""The durable store: WAL, synchronous writes, replays refused, resume."""

from __future__ import annotations

import pytest

from appliance.state.store import ReplayError, Store


def test_store_uses_wal_and_full_synchronous_writes(tmp_path):
    store = Store(tmp_path / "s.db")
    assert store.journal_mode() == "wal"
    assert store._rows("PRAGMA synchronous")[0][0] == 2  # FULL
    store.close()


def test_replayed_request_id_is_refused_and_changes_nothing(tmp_path):
    store = Store(tmp_path / "s.db")
    store.add_confirmation("req-000001", "stud_1", "installed", "pin", 1)
    with pytest.raises(ReplayError):
        store.add_confirmation("req-000001", "stud_2", "installed", "pin", 1)
    assert [c.component_id for c in store.confirmations()] == ["stud_1"]


def test_new_confirmation_supersedes_the_earlier_one_for_that_component(tmp_path):
    store = Store(tmp_path / "s.db")
    store.add_confirmation("req-000001", "stud_1", "installed", "pin", 1)
    store.add_confirmation("req-000002", "stud_1", "removed", "pin", 1)
    active = store.confirmations(active_only=True)
    assert [(c.component_id, c.action) for c in active] == [("stud_1", "removed")]


def test_resume_returns_latest_state_plan_and_active_confirmations_after_reopen(tmp_path):
    path = tmp_path / "s.db"
    store = Store(path)
    v = store.add_design({"frame_id": "F", "components": []}, "test")
    store.add_state(3, ["bottom_plate"], {"installed": ["bottom_plate"]}, v)
    store.add_state(7, ["bottom_plate", "stud_1"], {}, v)
    store.add_plan(7, {"assignments": [{"component_id": "stud_2", "robots": ["cobot_1"]}]}, v)
    store.add_confirmation("req-000009", "stud_3", "installed", "token", v)
    store.close()
    found = Store(path).resume()
    assert found.design_version == v
    assert found.installed == ["bottom_plate", "stud_1"] and found.cycle == 7
    assert found.plan["assignments"][0]["component_id"] == "stud_2"
    assert [c.component_id for c in found.confirmations] == ["stud_3"]


def test_identical_design_is_not_stored_twice_but_a_changed_one_is(tmp_path):
    store = Store(tmp_path / "s.db")
    a = store.add_design({"frame_id": "F", "components": [1]}, "a")
    assert store.add_design({"frame_id": "F", "components": [1]}, "again") == a
    b = store.add_design({"frame_id": "F", "components": [2]}, "usb")
    assert b == a + 1 and store.design()[0] == b
    assert [d["source"] for d in store.design_versions()] == ["a", "usb"]


def test_events_and_calibrations_are_kept_in_order(tmp_path):
    store = Store(tmp_path / "s.db")
    store.add_event("fault", "degraded", "camera down", {"part": "camera"})
    store.add_event("recovered", "info", "camera back")
    store.add_calibration([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], 0.2, "start")
    assert [e["kind"] for e in store.events()] == ["fault", "recovered"]
    assert store.events(kind="fault")[0]["data"] == {"part": "camera"}
    assert store.calibration()["error_in"] == 0.2
