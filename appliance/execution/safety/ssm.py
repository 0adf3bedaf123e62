"""Speed and separation monitoring in the form of ISO/TS 15066 (supplementary, not safety-rated).

Every camera frame the box hands over what stands above the table that no member explains
(`people_boxes`, design inches) and where each robot's arm is from its own report (base,
joint origins and tool, design frame). A box lying within a robot's arm capsules (its links
grown by `arm_radius_m` + Z_r) is that robot's arm and is left out; every other box is a
person. For each robot the distance d from the nearest person to its arm decides:

- d <= minimum distance (S_p at reduced speed): stop (hold);
- d <= protective separation distance (S_p at full speed): reduced speed;
- else full speed, once the person has been clear for `resume_clear_s` (no flapping).

No detection (no depth, the camera down) for `detection_reduced_s`: reduced speed; for
`detection_stop_s`: stop. Never full speed without a fresh frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from appliance.execution.poses import INCH_M
from appliance.execution.safety.settings import SeparationSettings

Point = tuple[float, float]
FULL, REDUCED, STOP = "full", "reduced", "stop"
_RANK = {FULL: 0, REDUCED: 1, STOP: 2}


@dataclass(frozen=True)
class Decision:
    """What one robot must do now, and why (one line for the crew)."""

    level: str
    reason: str = ""
    distance_m: float | None = None


@dataclass
class _Track:
    level: str = FULL
    better_since: float | None = None  # when a better level than the current one began to hold
    reason: str = ""


def segment_distance(p: Point, a: Point, b: Point) -> float:
    """Distance from point p to the segment a-b."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def box_to_arm(box: Sequence[float], arm: Sequence[Point]) -> float:
    """Horizontal distance from a box [x0, y0, x1, y1] (m) to an arm's polyline (m); 0 inside."""
    x0, y0, x1, y1 = box
    if any(x0 <= x <= x1 and y0 <= y <= y1 for x, y in arm):
        return 0.0
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    best = math.inf
    links = list(zip(arm, arm[1:], strict=False)) or [(arm[0], arm[0])]
    for a, b in links:
        best = min(best, *(segment_distance(c, a, b) for c in corners))
        # an arm link crossing the box edge-on: the box's edges to the link's ends
        for i in range(4):
            c, d = corners[i], corners[(i + 1) % 4]
            best = min(best, segment_distance(a, c, d), segment_distance(b, c, d))
    return best


def explained_by(box: Sequence[float], arm: Sequence[Point], radius_m: float) -> bool:
    """Whether every corner of the box lies within the arm's capsules (the robot's own arm)."""
    x0, y0, x1, y1 = box
    links = list(zip(arm, arm[1:], strict=False)) or [(arm[0], arm[0])]
    return all(any(segment_distance(c, a, b) <= radius_m for a, b in links)
               for c in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)))


@dataclass
class SeparationMonitor:
    """Per frame: people boxes + arms -> a Decision per robot (with the resume delay)."""

    settings: SeparationSettings
    clock: Callable[[], float]
    tracks: dict[str, _Track] = field(default_factory=dict)
    last_frame: float | None = None
    people_m: list[list[float]] = field(default_factory=list)  # last frame's people, metres

    def __post_init__(self) -> None:
        self.started = self.clock()

    def people(self, boxes_in: Sequence[Sequence[float]], arms: Mapping[str, Sequence[Point]]) -> list[list[float]]:
        """The boxes (inches -> metres) no robot's own arm explains."""
        radius = self.settings.arm_radius_m + self.settings.robot_uncertainty_m
        out = []
        for box in boxes_in:
            m = [float(v) * INCH_M for v in box]
            if any(arm and explained_by(m, arm, radius) for arm in arms.values()):
                continue
            out.append(m)
        return out

    def frame(self, boxes_in: Sequence[Sequence[float]] | None,
              arms: Mapping[str, Sequence[Point]]) -> dict[str, Decision]:
        """One camera frame (None: no depth / no frame) -> what each robot must do."""
        now = self.clock()
        s = self.settings
        wanted: dict[str, tuple[str, str, float | None]] = {}
        if boxes_in is None:
            silent = now - (self.last_frame if self.last_frame is not None else self.started)
            level = STOP if silent >= s.detection_stop_s else REDUCED if silent >= s.detection_reduced_s else None
            why = f"no person detection for {silent:.1f} s (camera or depth missing)"
            for robot in arms:
                current = self.tracks.get(robot, _Track()).level
                wanted[robot] = (level or current, why if level else self.tracks.get(robot, _Track()).reason, None)
        else:
            self.last_frame = now
            self.people_m = self.people(boxes_in, arms)
            for robot, arm in arms.items():
                d = min((box_to_arm(b, arm) for b in self.people_m), default=math.inf) if arm else math.inf
                d = max(0.0, d - s.arm_radius_m)
                if d <= s.minimum_m:
                    wanted[robot] = (STOP, f"person {d:.2f} m from {robot}: inside the minimum "
                                           f"distance {s.minimum_m:.2f} m", d)
                elif d <= s.separation_m:
                    wanted[robot] = (REDUCED, f"person {d:.2f} m from {robot}: inside the protective "
                                              f"separation distance {s.separation_m:.2f} m", d)
                else:
                    wanted[robot] = (FULL, "", None if math.isinf(d) else d)
        return {robot: self._settle(robot, *want, now) for robot, want in wanted.items()}

    def _settle(self, robot: str, level: str, reason: str, d: float | None, now: float) -> Decision:
        """Worse at once; better only after it held for `resume_clear_s`."""
        track = self.tracks.setdefault(robot, _Track())
        if _RANK[level] >= _RANK[track.level]:
            track.level, track.better_since = level, None
            track.reason = reason or track.reason
            if level == FULL:
                track.reason = ""
        else:
            if track.better_since is None:
                track.better_since = now
            if now - track.better_since >= self.settings.resume_clear_s:
                track.level, track.better_since, track.reason = level, None, reason
        if track.level == FULL:
            return Decision(FULL, "", d)
        why = track.reason
        if track.better_since is not None:
            why += f" (clear for {now - track.better_since:.1f} of {self.settings.resume_clear_s:g} s)"
        return Decision(track.level, why, d)


@dataclass
class SeparationGuard:
    """Applies the monitor's decisions to the robots every frame: reduced speed
    (`set_speed`; a robot that cannot scale its speed is held instead), a stop (a person hold,
    SafetyMonitor.hold_person), and full speed / resume once the person has been clear.

    `arms()` gives each robot's arm polyline in the design frame (metres) from its own report.
    `stop_latencies` (s): from the frame's hand-over to the stop command (make bench)."""

    monitor: SeparationMonitor
    safety: Any  # appliance.execution.safety.monitor.SafetyMonitor
    arms: Callable[[], Mapping[str, Sequence[Point]]]
    timer: Callable[[], float] = field(default=lambda: 0.0)
    decisions: dict[str, Decision] = field(default_factory=dict)
    stop_latencies: list[float] = field(default_factory=list)

    def frame(self, boxes_in: Sequence[Sequence[float]] | None) -> dict[str, Decision]:
        """One frame's people (None: no detection) -> slow, stop or resume each robot."""
        t0 = self.timer()
        decisions = self.monitor.frame(boxes_in, self.arms())
        for robot in list(decisions):  # a co-lift moves as one: its worst decision for all
            for partner in self.safety.partners_of(robot):
                if partner in decisions and _RANK[decisions[partner].level] > _RANK[decisions[robot].level]:
                    decisions[robot] = Decision(decisions[partner].level,
                                                f"partner {partner}: {decisions[partner].reason}")
        reduced = self.monitor.settings.reduced_speed
        for robot, decision in decisions.items():
            driver = self.safety.drivers[robot]
            kind = "detection" if boxes_in is None else "person"
            if decision.level == STOP or (decision.level == REDUCED and not driver.speed_scaled):
                before = robot in self.safety.stops
                self.safety.hold_person(robot, kind, decision.reason)
                if not before and robot in self.safety.stops:
                    self.stop_latencies.append(self.timer() - t0)
            elif decision.level == REDUCED:
                self.safety.release_person(robot)
                if driver.speed != reduced:
                    driver.set_speed(reduced)
            else:
                self.safety.release_person(robot)
                if driver.speed != 1.0:
                    driver.set_speed(1.0)
        self.decisions = decisions
        return decisions


def arm_polylines(drivers: Mapping[str, Any], bases: Mapping[str, Any]) -> dict[str, list[Point]]:
    """Each robot's arm in the design frame (m): its base, the joint origins it reports, its
    tool (RobotStatus.tcp / joints in its base frame; `bases`: robot -> base Pose in design)."""
    out: dict[str, list[Point]] = {}
    for robot, driver in drivers.items():
        base = bases.get(robot)
        if base is None:
            out[robot] = []
            continue
        status = driver.status()
        points = [(base.x, base.y)]
        for pose in (*status.joints, *((status.tcp,) if status.tcp is not None else ())):
            x, y = _to_design(base, pose)
            points.append((x, y))
        out[robot] = points
    return out


def _to_design(base: Any, pose: Any) -> Point:
    c, s = math.cos(base.yaw), math.sin(base.yaw)
    return base.x + c * pose.x - s * pose.y, base.y + s * pose.x + c * pose.y
