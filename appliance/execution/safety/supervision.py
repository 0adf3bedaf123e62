"""Supervised motions: a timeout from each motion's distance and speed, "reached" with the
orientation too, and the segments a motion is made of (approach, target, grip, retreat)."""

from __future__ import annotations

import math

import numpy as np

from appliance.execution.driver import Motion
from appliance.execution.poses import Pose


def travel_s(distance_m: float, speed_mps: float, accel_mps2: float) -> float:
    """Time of a straight move of `distance_m` with a trapezoidal (or triangular) speed profile."""
    if distance_m <= 0:
        return 0.0
    ramp = speed_mps / accel_mps2  # time to reach full speed
    if distance_m <= speed_mps * ramp:  # never reaches full speed
        return 2.0 * math.sqrt(distance_m / accel_mps2)
    return distance_m / speed_mps + ramp


def segments(motion: Motion, start: Pose | None = None) -> list[tuple[str, Pose | bool]]:
    """What a driver does for a motion, in order: ("travel", pose) / ("straight", pose) /
    ("grip", closed). Approach from `approach_m` above, retreat by `retreat_m` (0 = none)."""
    steps: list[tuple[str, Pose | bool]] = []
    target = motion.target if not motion.in_place or start is None else start
    if not motion.in_place:
        if motion.approach_m > 0:
            steps += [("travel", target.raised(motion.approach_m)), ("straight", target)]
        else:
            steps.append(("travel", target))
    if motion.grip != "keep":
        steps.append(("grip", motion.grip == "close"))
    retreat = motion.retreat_m or 0.0
    if retreat > 0:
        steps.append(("straight", target.raised(retreat)))
    return steps


def path_length(motion: Motion, start: Pose | None) -> float:
    """The tool's path length for a motion from `start` (None: its approach only), metres."""
    at = start
    total = 0.0
    for kind, arg in segments(motion, start):
        if kind == "grip" or not isinstance(arg, Pose):
            continue
        if at is not None:
            total += at.distance(arg)
        at = arg
    return total


def motion_timeout(motion: Motion, start: Pose | None, speed_mps: float, accel_mps2: float,
                   grip_s: float, factor: float, floor_s: float, speed: float = 1.0) -> float:
    """The time a motion may take before it fails: `factor` times its time from distance and
    speed (slowed by the speed fraction in force), plus grip time and `floor_s`; at least
    its shared duration when it has one."""
    v = speed_mps * max(speed, 1e-3)
    moving = sum(travel_s(d, v, accel_mps2) for d in _legs(motion, start))
    grips = sum(1 for kind, _ in segments(motion, start) if kind == "grip") * grip_s
    expected = max(moving + grips, motion.duration_s or 0.0)
    return factor * expected + floor_s


def _legs(motion: Motion, start: Pose | None) -> list[float]:
    at, legs = start, []
    for kind, arg in segments(motion, start):
        if kind == "grip" or not isinstance(arg, Pose):
            continue
        legs.append(at.distance(arg) if at is not None else 0.5)  # unknown start: half a metre
        at = arg
    return legs


def angle_between(a: Pose, b: Pose) -> float:
    """The rotation angle taking a's orientation to b's, radians."""
    r = a.rotation().T @ b.rotation()
    return float(math.acos(max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0))))


def reached(actual: Pose, target: Pose, within_m: float, within_rad: float) -> tuple[bool, str]:
    """Whether the tool is at the target in position and orientation; why not, when not."""
    off_m = actual.distance(target)
    off_rad = angle_between(actual, target)
    if off_m > within_m:
        return False, f"{off_m * 1000:.0f} mm from its target"
    if off_rad > within_rad:
        return False, f"turned {math.degrees(off_rad):.1f} deg from its target orientation"
    return True, ""
