"""A joint motion of a coalition: every end on one shared time base, one barrier per segment.

Used after the crew acknowledged a held co-lift: lower the member together to the stock (or,
when every end is already placed, let go there together), or let go in place once the crew
has taken the member by hand; then rise together. Each segment starts on every robot in the
same call with the same `duration_s`, and the next segment starts only when every robot
finished this one. A robot that fails or stops ends it: the caller holds the coalition again.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from appliance.execution.driver import CobotDriver, CobotError, Motion, MotionState
from appliance.execution.poses import Pose
from appliance.execution.safety.supervision import travel_s
from appliance.execution.targets import RobotTargets

#: the shared time base of a joint segment: the slowest end at this tool speed (m/s) and accel
JOINT_SPEED_MPS, JOINT_ACCEL_MPS2, GRIP_S = 0.1, 0.5, 0.5


@dataclass
class CoMotion:
    """Segments (robot -> Motion) run together; `step()` each tick: running / done / failed."""

    component_id: str
    drivers: Mapping[str, CobotDriver]
    segments: list[dict[str, Motion]]
    index: int = 0
    handles: dict[str, int] = field(default_factory=dict)
    state: str = "running"
    reason: str = ""
    task: Any = None  # the executor's held task this resolves

    def step(self) -> str:
        """Advance: start the current segment on every robot, or wait for all of them."""
        while self.state == "running":
            if self.index >= len(self.segments):
                self.state = "done"
                break
            segment = self.segments[self.index]
            if not self.handles:
                for robot, motion in segment.items():
                    try:
                        self.handles[robot] = self.drivers[robot].start(motion)
                    except CobotError as exc:
                        return self._fail(f"{robot} refused {motion.kind}: {exc.message}")
                return self.state
            states = {r: self.drivers[r].poll(h) for r, h in self.handles.items()}
            bad = [(r, s) for r, s in states.items()
                   if s.state in (MotionState.FAILED, MotionState.CANCELLED)]
            if bad:
                robot, status = bad[0]
                return self._fail(f"{robot} {segment[robot].kind}: {status.reason or status.state.value}")
            if all(s.state is MotionState.SUCCEEDED for s in states.values()):
                self.index, self.handles = self.index + 1, {}
                continue
            return self.state
        return self.state

    def _fail(self, reason: str) -> str:
        for robot, handle in self.handles.items():
            self.drivers[robot].cancel(handle)
        self.state, self.reason = "failed", reason
        return self.state


def _shared_duration(legs: Mapping[str, float], grip: bool) -> float:
    """The slowest end's time for its leg at the joint speed (every end takes this long)."""
    slowest = max(legs.values(), default=0.0)
    return travel_s(slowest, JOINT_SPEED_MPS, JOINT_ACCEL_MPS2) + (GRIP_S if grip else 0.0)


def _at(driver: CobotDriver, fallback: Pose) -> Pose:
    tcp = driver.status().tcp
    return tcp if tcp is not None else fallback


def lower_together(cid: str, drivers: Mapping[str, CobotDriver], targets: Mapping[str, RobotTargets],
                   placed: set[str]) -> CoMotion:
    """Every end lowered to the stock together (or, all placed, let go there), then all rise."""
    robots = sorted(targets)
    partners = {r: tuple(x for x in robots if x != r) for r in robots}
    all_placed = set(robots) <= placed
    goal = {r: (targets[r].place if all_placed else targets[r].pick) for r in robots}
    segments: list[dict[str, Motion]] = []
    if not all_placed:
        legs = {r: _at(drivers[r], goal[r]).distance(goal[r]) for r in robots}
        d = _shared_duration(legs, grip=False)
        segments.append({r: Motion("put_back", cid, goal[r], 0.0, "keep", 0.0, partners[r],
                                   duration_s=d) for r in robots})
    segments += _let_go_and_rise(cid, goal, {r: targets[r].approach_m for r in robots}, partners)
    return CoMotion(cid, drivers, segments)


def let_go_in_place(cid: str, drivers: Mapping[str, CobotDriver],
                    targets: Mapping[str, RobotTargets]) -> CoMotion:
    """The crew holds the member: every gripper opens where it is, then all rise together."""
    robots = sorted(targets)
    partners = {r: tuple(x for x in robots if x != r) for r in robots}
    where = {r: _at(drivers[r], targets[r].pick) for r in robots}
    return CoMotion(cid, drivers, _let_go_and_rise(cid, where, {r: targets[r].approach_m for r in robots},
                                                   partners, in_place=True))


def _let_go_and_rise(cid: str, at: Mapping[str, Pose], rise: Mapping[str, float],
                     partners: Mapping[str, tuple[str, ...]], in_place: bool = False
                     ) -> list[dict[str, Motion]]:
    robots = sorted(at)
    open_s = _shared_duration({}, grip=True)
    rise_s = _shared_duration(dict(rise), grip=False)
    return [
        {r: Motion("release", cid, at[r], 0.0, "open", 0.0, partners[r], duration_s=open_s,
                   in_place=in_place) for r in robots},
        {r: Motion("retreat", cid, at[r], 0.0, "keep", rise[r], partners[r], duration_s=rise_s,
                   in_place=True) for r in robots},
    ]
