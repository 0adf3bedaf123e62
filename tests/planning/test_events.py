"""Event detection (eq. 2): what robot execution explains is no event."""

from __future__ import annotations

from appliance.state.events import RobotFailure, detect_event

V = {"a", "b", "c", "d"}


def test_expected_robot_install_is_no_event() -> None:
    assert detect_event(V, V - {"a"}, expected_installs={"a"}) is None


def test_unplanned_install_is_a_human_install_and_cancels_its_task() -> None:
    event = detect_event(V, V - {"b"}, planned={"b": frozenset({"cobot_1"})})
    assert event is not None and event.kinds == ["human_install"]
    assert event.cancelled == {"b"}


def test_component_reappearing_in_U_is_a_human_removal() -> None:
    event = detect_event(V - {"a", "b"}, V - {"b"})
    assert event is not None and event.human_removals == {"a"}


def test_reported_failure_is_a_robot_failure_event() -> None:
    fail = RobotFailure("c", ("cobot_2",), "gripper fault")
    event = detect_event(V, V, failures=[fail])
    assert event is not None and event.kinds == ["robot_failure"]


def test_reported_install_not_seen_is_an_unexplained_change() -> None:
    event = detect_event(V, V, expected_installs={"d"})
    assert event is not None and event.kinds == ["unexplained_change"] and event.unexplained == {"d"}
    assert event.to_json()["unexplained"] == ["d"]
