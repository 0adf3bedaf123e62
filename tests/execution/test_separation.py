"""Speed and separation monitoring (ISO/TS 15066 form; supplementary, not safety-rated) on
virtual cobots with an injected clock: reduced speed inside the protective separation
distance, a stop inside the minimum distance, resume only after the person has been clear
for the stated time, and no detection means reduced speed, then a stop."""

from __future__ import annotations

import pytest

from appliance.execution.driver import CobotHeldError, Motion
from appliance.execution.poses import INCH_M, Pose
from appliance.execution.safety.monitor import SafetyMonitor
from appliance.execution.safety.settings import SeparationSettings
from appliance.execution.safety.ssm import (
    FULL,
    REDUCED,
    STOP,
    SeparationGuard,
    SeparationMonitor,
    arm_polylines,
)
from appliance.execution.settings import ActionDurations
from appliance.execution.virtual import VirtualCobot

BASE = Pose(1.0, 0.0, 0.0, frame="design")  # the robot stands at x = 1 m, y = 0 on the table


class Clock:
    now = 0.0

    def __call__(self) -> float:
        return self.now


def _box_at(x_m: float, y_m: float, half_m: float = 0.1) -> list[float]:
    """A person's box (design inches) centred at (x, y) metres."""
    return [(v) / INCH_M for v in (x_m - half_m, y_m - half_m, x_m + half_m, y_m + half_m)]


@pytest.fixture
def cell():
    clock = Clock()
    robot = VirtualCobot("cobot_1", ActionDurations(move=10.0), clock=clock)
    robot.connect()
    robot.pose = Pose(0.4, 0.0, 0.3, frame="cobot_1")  # its tool, 0.4 m out along x
    settings = SeparationSettings()
    safety = SafetyMonitor({"cobot_1": robot})
    guard = SeparationGuard(SeparationMonitor(settings, clock), safety,
                            lambda: arm_polylines({"cobot_1": robot}, {"cobot_1": BASE}), clock)
    return clock, robot, settings, guard, safety


def test_the_distances_follow_iso_ts_15066_formula_1() -> None:
    s = SeparationSettings()
    v_r = s.robot_speed_mps
    expected = (s.person_speed_mps * (s.reaction_s + s.stopping_s) + v_r * s.reaction_s
                + v_r ** 2 / (2 * s.stop_decel_mps2) + s.intrusion_m + s.person_uncertainty_m
                + s.robot_uncertainty_m)
    assert s.separation_m == pytest.approx(expected)
    assert s.minimum_m < s.separation_m  # the stop distance is S_p at the reduced speed


def test_a_person_slows_then_stops_the_robot_and_it_resumes_only_after_the_clear_time(cell) -> None:
    clock, robot, s, guard, safety = cell
    tool_x = BASE.x + 0.4
    handle = robot.start(Motion("move", "stud_1", Pose(0.2, 0.3, 0.3, frame="cobot_1")))
    far = tool_x + s.separation_m + 0.5
    assert guard.frame([_box_at(far, 0.0)])["cobot_1"].level == FULL
    mid = tool_x + (s.separation_m + s.minimum_m) / 2 + s.arm_radius_m + 0.1
    decision = guard.frame([_box_at(mid, 0.0)])["cobot_1"]
    assert decision.level == REDUCED and "protective separation" in decision.reason
    assert robot.speed == s.reduced_speed
    near = tool_x + 0.3
    decision = guard.frame([_box_at(near, 0.0)])["cobot_1"]
    assert decision.level == STOP and "minimum distance" in decision.reason
    assert robot.held and not robot.moving()  # the running motion stopped
    assert robot.poll(handle).state.value != "running"
    with pytest.raises(CobotHeldError):
        robot.start(Motion("move", "stud_1", Pose(0.2, 0.3, 0.3, frame="cobot_1")))
    assert safety.stopped()[0]["kind"] == "person"
    assert guard.stop_latencies and guard.stop_latencies[0] >= 0.0
    # the person steps back out: the stop holds until they have been clear resume_clear_s
    clock.now += 0.5
    assert guard.frame([_box_at(far, 0.0)])["cobot_1"].level == STOP
    clock.now += s.resume_clear_s - 0.1
    assert guard.frame([_box_at(far, 0.0)])["cobot_1"].level == STOP and robot.held
    clock.now += 0.2
    assert guard.frame([_box_at(far, 0.0)])["cobot_1"].level == FULL
    assert not robot.held and robot.speed == 1.0 and safety.stopped() == []


def test_the_robots_own_arm_is_explained_from_its_reported_pose_not_discarded_by_region(cell) -> None:
    clock, robot, s, guard, _ = cell
    arm_box = _box_at(BASE.x + 0.2, 0.0, half_m=0.03)  # on the link from base to tool
    assert guard.frame([arm_box])["cobot_1"].level == FULL
    robot.pose = Pose(0.0, 0.6, 0.3, frame="cobot_1")  # the arm swung away: that is a person
    assert guard.frame([arm_box])["cobot_1"].level == STOP


def test_no_detection_slows_then_stops_and_never_runs_at_full_speed(cell) -> None:
    clock, robot, s, guard, safety = cell
    assert guard.frame([])["cobot_1"].level == FULL
    clock.now += s.detection_reduced_s
    decision = guard.frame(None)["cobot_1"]
    assert decision.level == REDUCED and "no person detection" in decision.reason
    assert robot.speed == s.reduced_speed
    clock.now += s.detection_stop_s - s.detection_reduced_s
    assert guard.frame(None)["cobot_1"].level == STOP and robot.held
    assert safety.stopped()[0]["kind"] == "detection"
    clock.now += 0.1
    assert guard.frame([])["cobot_1"].level == STOP  # a fresh frame: clear for resume_clear_s first
    clock.now += s.resume_clear_s + 0.01
    assert guard.frame([])["cobot_1"].level == FULL and not robot.held
