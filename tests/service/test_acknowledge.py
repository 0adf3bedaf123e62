"""The crew acknowledges stops over REST (real loop, store and uvicorn on loopback): a PIN is
required (401 changes nothing), a fault that has not cleared is refused with the reason
(409), and every acknowledgement is stored with who and when."""

from __future__ import annotations

from tests.service.conftest import PIN, bearer


def _ack(svc, target, action, headers=None):
    return svc.client.post("/v1/acknowledge", json={"target": target, "action": action},
                           headers={"X-Crew-PIN": PIN} if headers is None else headers)


def test_a_stop_needs_the_crews_pin_and_a_cleared_fault_and_is_audited(svc):
    cobot = svc.loop.services.executor.drivers["cobot_1"]
    cobot.inject("emergency_stop")  # before it carries anything (co-lifts: test_recovery.py)
    svc.cycle()
    stops = {s["robot"]: s for s in svc.client.get("/v1/stops").json()["stops"]}
    assert stops["cobot_1"]["mode"] == "emergency_stop" and "emergency stop" in stops["cobot_1"]["reason"]

    denied = _ack(svc, "cobot_1", "reset_fault", headers={})
    assert denied.status_code == 401
    assert _ack(svc, "cobot_1", "reset_fault", headers={"X-Crew-PIN": "000000"}).status_code == 401
    assert not cobot.status().available and cobot.acks == []  # nothing reached the robot

    refused = _ack(svc, "cobot_1", "reset_fault")  # the button on the robot is still pressed
    assert refused.status_code == 409 and "emergency stop" in refused.json()["error"]
    assert not cobot.status().available

    cobot.release_estop()  # someone pulled the e-stop button up at the cell
    svc.cycle()
    assert not cobot.status().available  # released is not reset: the box does not reset it
    ok = _ack(svc, "cobot_1", "reset_fault")
    assert ok.status_code == 200, ok.text
    assert ok.json()["by"] == "pin" or ok.json()["by"].startswith("pin")
    assert cobot.status().available
    svc.cycle()
    assert "cobot_1" not in {s["robot"] for s in svc.client.get("/v1/stops").json()["stops"]}
    events = [e for e in svc.store.events(limit=50) if e["kind"] == "acknowledge"]
    assert [e["data"]["ok"] for e in events][-2:] == [False, True]
    assert all(e["data"]["who"] for e in events)


def test_bad_acknowledgements_are_one_line_errors_that_change_nothing(svc):
    svc.cycle()
    assert _ack(svc, "cobot_9", "reset_fault").status_code == 409
    assert "unknown action" in _ack(svc, "cobot_1", "format_disk").json()["error"]
    assert "no held co-lift" in _ack(svc, "stud_1", "lower_together").json()["error"]
    bad = svc.client.post("/v1/acknowledge", json={"target": "cobot_1"}, headers=bearer())
    assert bad.status_code == 422 and "action" in bad.json()["error"]


def test_a_held_robot_is_shown_held_with_its_reason_not_as_not_answering(svc):
    cobot = svc.loop.services.executor.drivers["cobot_2"]
    cobot.hold_for("person 1.2 m from cobot_2")
    svc.cycle()
    robot = svc.client.get("/status").json()["robots"]["robots"]["cobot_2"]
    assert robot["fault"] == "held (person 1.2 m from cobot_2): waiting for the crew"
    assert "not answering" not in str(svc.client.get("/health").json())
