"""Holds robots on their drivers' own status events and keeps every stop for the crew.

Supplementary to the cell's safety-rated devices (the robots' safety controllers, scanners or
light curtains, the e-stop chain), never a replacement; not safety-rated (docs/safety.md).

- A robot of a coalition that carries a member (`carry`) faults, is lost or stops: every
  partner is held at once (`CobotDriver.hold_for`: a controlled stop, grippers unchanged, no
  later motion) from the faulted driver's own callback thread, not from the loop's tick.
  The faulted robot is held too, so clearing its fault does not let it move on its own.
- Every stop is kept (`stops`) with its reason until the crew acknowledges it: only
  `acknowledge` (the crew's PIN-checked request, audited by the caller) clears a fault,
  enables, powers on, releases brakes or lifts a hold; a refusal says why.
- `hold_person` / `release_person` are the speed-and-separation monitor's stops (ssm.py):
  those alone lift without the crew, once the person has been clear for the stated time.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from appliance.errors import FramewrightError
from appliance.execution.driver import ACK_ACTIONS, CobotDriver, CobotError, RobotMode, RobotStatus

log = logging.getLogger(__name__)

#: the crew's ways out of a held co-lift (besides the drivers' own ACK_ACTIONS)
COLIFT_ACTIONS = ("lower_together", "member_taken")
ACTIONS = ACK_ACTIONS + COLIFT_ACTIONS


class AcknowledgeRefused(FramewrightError):
    """The crew's acknowledgement cannot be taken now (the fault has not cleared...)."""

    def __init__(self, robot: str, reason: str) -> None:
        super().__init__(f"{robot}: {reason}")
        self.robot, self.reason = robot, reason


@dataclass
class Stop:
    """One robot stopped: why, since when, and what it is part of (for the page and the log)."""

    robot: str
    kind: str  # "fault" (its own), "partner" (a co-lift partner's), "person", "detection"
    reason: str
    since: float  # wall-clock seconds
    component: str | None = None
    partners: tuple[str, ...] = ()
    seen_at: float = 0.0  # monotonic: the box saw the cause (driver callback)
    held_at: float | None = None  # monotonic: this robot's hold was commanded

    def as_dict(self) -> dict[str, Any]:
        """JSON for the status page."""
        return {"robot": self.robot, "kind": self.kind, "reason": self.reason, "since": self.since,
                "component": self.component, "partners": list(self.partners)}


@dataclass
class Acknowledgement:
    """Who acknowledged what, when, and with which outcome (the audit trail)."""

    robot: str
    action: str
    who: str
    at: float
    ok: bool
    detail: str = ""


@dataclass
class SafetyMonitor:
    """Event-driven holds for co-lifts, the stops the crew sees, and their acknowledgements."""

    drivers: Mapping[str, CobotDriver]
    clock: Callable[[], float] = time.monotonic
    wall: Callable[[], float] = time.time
    stops: dict[str, Stop] = field(default_factory=dict)
    acknowledgements: list[Acknowledgement] = field(default_factory=list)
    carrying: dict[str, frozenset[str]] = field(default_factory=dict)  # member -> its coalition
    #: halt latencies (s) from seeing a co-lift fault to the last partner's hold (make bench)
    halt_latencies: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.lock = threading.RLock()
        for name, driver in self.drivers.items():
            driver.subscribe(functools.partial(self.on_status, name))

    # -- events ------------------------------------------------------------------------
    def carry(self, carried: Mapping[str, frozenset[str]]) -> None:
        """The members coalitions hold now (member -> coalition; the executor's every tick).
        A member carried by a robot already stopped holds its partners at once."""
        with self.lock:
            self.carrying = {cid: frozenset(co) for cid, co in carried.items() if len(co) > 1}
            robots = {r for co in self.carrying.values() for r in co}
        for robot in sorted(robots):
            status = self.drivers[robot].status()
            if not status.available:
                self.on_status(robot, status)

    def on_status(self, robot: str, status: RobotStatus) -> None:
        """A driver's status changed (its own thread): a stopped carrier holds its coalition.

        A robot not yet connected (or closed) is no stop; a stop of a robot that carried
        nothing and is available again without a hold (a link that came back) goes."""
        if status.mode is RobotMode.DISCONNECTED:
            return
        if status.available:
            with self.lock:
                stop = self.stops.get(robot)
                if stop is not None and stop.kind == "fault" and stop.component is None \
                        and not self.drivers[robot].held:
                    del self.stops[robot]
            return
        seen = self.clock()
        with self.lock:
            carried = [(cid, co) for cid, co in self.carrying.items() if robot in co]
            own = self.stops.get(robot)
            if own is None or own.kind in ("partner", "person", "detection"):
                cid = carried[0][0] if carried else None
                partners = tuple(sorted(carried[0][1] - {robot})) if carried else ()
                self.stops[robot] = Stop(robot, "fault", status.why, self.wall(), cid, partners, seen)
            else:
                own.reason = status.why
            for cid, coalition in carried:
                self._hold_coalition(robot, cid, coalition, status.why, seen)

    def _hold_coalition(self, robot: str, cid: str, coalition: frozenset[str], why: str,
                        seen: float) -> None:
        partners = tuple(sorted(coalition - {robot}))
        last: float | None = None
        for partner in partners:
            driver = self.drivers[partner]
            if driver.held:
                continue
            reason = f"partner {robot} stopped while carrying {cid} ({why}): holding, grip closed"
            driver.hold_for(reason)
            last = self.clock()
            if partner not in self.stops or self.stops[partner].kind in ("person", "detection"):
                self.stops[partner] = Stop(partner, "partner", reason, self.wall(), cid,
                                           tuple(sorted(coalition - {partner})), seen, last)
            log.warning("cobot %s held: %s", partner, reason)
        if not self.drivers[robot].held:
            self.drivers[robot].hold_for(f"stopped while carrying {cid} with {', '.join(partners)}")
        if last is not None:
            self.halt_latencies.append(last - seen)

    def hold(self, robot: str, kind: str, reason: str, component: str | None = None,
             partners: tuple[str, ...] = ()) -> None:
        """Hold a robot for the crew (a failure the executor saw, e.g. a sync timeout)."""
        now = self.clock()
        with self.lock:
            driver = self.drivers[robot]
            if not driver.held:
                driver.hold_for(reason)
            if robot not in self.stops or self.stops[robot].kind in ("person", "detection"):
                self.stops[robot] = Stop(robot, kind, reason, self.wall(), component, partners,
                                         now, self.clock())

    def partners_of(self, robot: str) -> set[str]:
        """The robots carrying a member together with `robot` now."""
        with self.lock:
            return {r for co in self.carrying.values() if robot in co for r in co} - {robot}

    def note_halt(self, coalition: list[str], newly_held: list[str]) -> None:
        """The executor held a coalition on its tick (it saw the failure first): the halt
        latency from the moment the box saw the robot's own stop."""
        with self.lock:
            seen = [s.seen_at for r, s in self.stops.items() if r in coalition and s.kind == "fault"]
            if seen and newly_held:
                self.halt_latencies.append(self.clock() - min(seen))

    def hold_person(self, robot: str, kind: str, reason: str) -> None:
        """The separation monitor stops a robot for a person (or for no detection); its
        co-lift partners stop with it (one member, one time base)."""
        with self.lock:
            for who in [robot, *sorted(self.partners_of(robot))]:
                why = reason if who == robot else f"partner {robot} stopped: {reason}"
                if who in self.stops:
                    if self.stops[who].kind in ("person", "detection"):
                        self.stops[who].reason = why
                    continue
                self.stops[who] = Stop(who, kind, why, self.wall(), seen_at=self.clock())
                self.drivers[who].hold_for(why)
                self.stops[who].held_at = self.clock()

    def release_person(self, robot: str, by: str = "separation monitor") -> bool:
        """Lift a person stop once the person has been clear long enough (nothing else)."""
        with self.lock:
            stop = self.stops.get(robot)
            if stop is None or stop.kind not in ("person", "detection"):
                return False
            try:
                self.drivers[robot].acknowledge("resume", by)
            except CobotError as exc:
                stop.reason = f"{stop.reason}; cannot resume: {exc.message}"
                return False
            del self.stops[robot]
            return True

    # -- the crew --------------------------------------------------------------------------
    def stopped(self) -> list[dict[str, Any]]:
        """Every stopped or held robot with its reason (the status page's list)."""
        with self.lock:
            out = {r: s.as_dict() for r, s in self.stops.items()}
        for name, driver in self.drivers.items():
            status = driver.status()
            if name in out:
                out[name]["mode"] = status.mode.value
                out[name]["cleared"] = status.available
                if not status.available and out[name]["kind"] != "fault":
                    out[name]["reason"] += f"; now {status.why}"
            elif not status.available or driver.held:
                out[name] = {"robot": name, "kind": "fault" if not status.available else "held",
                             "reason": status.why if not status.available else driver.held,
                             "since": None, "component": None, "partners": [],
                             "mode": status.mode.value, "cleared": status.available}
        return [out[name] for name in sorted(out)]

    def acknowledge(self, robot: str, action: str, who: str) -> str:
        """The crew's acknowledgement (already PIN-checked); raises AcknowledgeRefused with why.

        Driver actions (ACK_ACTIONS) go to the robot; "resume" also needs every partner of a
        held co-lift clear (else lower it together or take it by hand: the executor's side)."""
        if robot not in self.drivers:
            raise AcknowledgeRefused(robot, "no such robot")
        if action not in ACK_ACTIONS:
            raise AcknowledgeRefused(robot, f"unknown action {action!r}; use one of {ACTIONS}")
        with self.lock:
            stop = self.stops.get(robot)
            if action == "resume" and stop is not None and stop.component is not None:
                raise AcknowledgeRefused(robot, f"holds {stop.component} with "
                                         f"{', '.join(stop.partners)}: lower it together or "
                                         "confirm the crew took it")
            driver = self.drivers[robot]
            try:
                driver.acknowledge(action, who)
            except CobotError as exc:
                self._audit(robot, action, who, False, exc.message)
                raise AcknowledgeRefused(robot, f"{action} refused: {exc.message}") from None
            status = driver.status()
            if action == "resume" or (status.available and not driver.held and stop is not None
                                      and stop.kind == "fault" and stop.component is None):
                self.stops.pop(robot, None)
            self._audit(robot, action, who, True)
            return status.why if not status.available else "ready"

    def clear(self, robots: frozenset[str] | set[str], who: str, why: str) -> None:
        """A co-lift resolved by the crew: its robots' stops and holds go (executor's side)."""
        with self.lock:
            for robot in sorted(robots):
                self.stops.pop(robot, None)
                if self.drivers[robot].held:
                    self.drivers[robot].acknowledge("resume", who)
                self._audit(robot, why, who, True)

    def _audit(self, robot: str, action: str, who: str, ok: bool, detail: str = "") -> None:
        self.acknowledgements.append(Acknowledgement(robot, action, who, self.wall(), ok, detail))
        log.info("acknowledgement %s %s by %s: %s %s", robot, action, who,
                 "ok" if ok else "refused", detail)
