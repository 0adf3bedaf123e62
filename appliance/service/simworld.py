"""The executor as the loop sees it, and the simulated world of the embedded default.

`SimWorld` is what is physically on the table in simulation: members the virtual cobots
finished and members a simulated crew installed (and sometimes confirmed on the HTTP
interface). The sim camera renders exactly this set; the loop must find it by perception.
"""

from __future__ import annotations

import logging
import random
import uuid
from collections.abc import Callable, Mapping
from typing import Any

from appliance.design.model import Design

log = logging.getLogger(__name__)


class ExecutionAdapter:
    """Wraps the Executor: collects completions and failures for event detection."""

    def __init__(self, executor: Any, drivers: Mapping[str, Any], world: SimWorld | None = None,
                 people: Any = None):
        self.executor = executor
        self.drivers = dict(drivers)
        self.world = world
        self.people = people  # appliance.execution.people.PeopleTracker (None: nobody seen)
        self.reconnector: Any = None  # appliance.execution.liveness.Reconnector, if started
        self.guard: Any = None  # appliance.execution.safety.ssm.SeparationGuard, if enabled
        self.completed: dict[str, int] = {}  # component -> executor tick it was reported done
        self.failures: list[Any] = []
        self.ticks = 0
        self.waiting: list[Any] = []

    def update(self, plan: Any) -> None:
        """BT_Update from the new plan."""
        self.executor.update(plan)
        self.waiting = list(getattr(plan, "waiting", ()))  # robots a person keeps from tasks

    def adopt(self, plan_json: dict[str, Any]) -> None:
        """After a restart: robots still holding a member of the stored plan put it back first."""
        assignments = {a["component_id"]: a["robots"] for a in plan_json.get("assignments", [])}
        for robot, cid in self.executor.adopt(assignments):
            log.warning("cobot %s still holds %s after the restart: putting it back first", robot, cid)

    def tick(self) -> None:
        """Tick every tree; finished members are physically on the table in simulation."""
        report = self.executor.tick()
        self.ticks += 1
        for done in report.completed:
            self.completed[done.component_id] = self.ticks
            if self.world is not None:
                self.world.robot_installed(done.component_id)
        self.failures.extend(report.failures)

    def feasibility(self, people: list[list[float]] | None) -> tuple[list[Any], list[str]]:
        """People regions (perceived occupancy, robots' own targets left out) and robots out of service."""
        regions = []
        if self.guard is not None:  # every frame: slow or stop robots near people
            self.guard.frame(people)
        if self.people is not None:
            regions = self.people.update(people, self.executor.busy())
        return regions, self.executor.unavailable()

    def working(self, model: Any) -> dict[str, tuple[str, float]]:
        """Robot -> (task, cycles it still needs): the planner's `working=` hint."""
        return self.executor.working(model)

    def take_reports(self, installed: set[str], grace: int) -> tuple[set[str], list[Any]]:
        """Robot installs to treat as expected now, and failures since the last call.

        An install counts once perception sees it, or after `grace` ticks (then, if perception
        still does not see it, event detection calls it unexplained).
        """
        expected = {c for c, t in self.completed.items()
                    if c in installed or self.ticks - t >= grace}
        for cid in expected:
            self.completed.pop(cid, None)
        failures, self.failures = self.failures, []
        return expected, failures

    def snapshot(self) -> dict[str, Any]:
        """What each robot does now, its driver health, and the trees."""
        busy = self.executor.busy()
        robots: dict[str, Any] = {}
        for name, driver in self.drivers.items():
            health = driver.health()
            robots[name] = {"component": busy.get(name), "busy": busy.get(name) is not None,
                            "action": _action(self.executor, name) if busy.get(name) else "idle",
                            "fault": None if health.get("ok", True) else _fault(health),
                            "driver": health.get("driver"), "held": health.get("held"),
                            "waiting": [{"region": [g.x0, g.y0, g.x1, g.y1], "components": list(c)}
                                        for r, g, c in self.waiting if r == name]}
        people = [[r.x0, r.y0, r.x1, r.y1] for r in getattr(self.people, "regions", [])]
        safety = getattr(self.executor, "safety", None)
        stops = safety.stopped() if safety is not None else []
        held = [{"component_id": cid, "robots": sorted(t.ctx.coalition),
                 "reason": " ".join(t.ctx.failure[1:]) if t.ctx.failure else "held"}
                for cid, t in getattr(self.executor, "frozen", {}).items()]
        return {"robots": robots, "tick": self.executor.tick_count, "people": people,
                "stops": stops, "held_members": held}

    def frozen_members(self) -> set[str]:
        """Members a stopped coalition holds (kept out of the plan until the crew acts)."""
        frozen = getattr(self.executor, "frozen_members", None)
        return set(frozen()) if frozen is not None else set()

    def acknowledge(self, target: str, action: str, who: str) -> str:
        """The crew's acknowledgement (PIN-checked by the caller): a robot's stop, or a held
        member's way out (lower_together / member_taken). Raises AcknowledgeRefused."""
        from appliance.execution.safety.monitor import COLIFT_ACTIONS

        if action in COLIFT_ACTIONS:
            return str(self.executor.resolve(target, action, who))
        return str(self.executor.safety.acknowledge(target, action, who))

    def stop(self) -> None:
        """Halt every tree (cancels running motions) and disconnect the cobots."""
        from py_trees.common import Status

        if self.reconnector is not None:
            self.reconnector.stop()
        for queue in self.executor.queues.values():
            queue.stop(Status.INVALID)
        for driver in self.drivers.values():
            driver.close()


def _action(executor: Any, robot: str) -> str:
    """The name of the running leaf of a robot's tree ('move', 'pick', ...)."""
    queue = executor.queues.get(robot)
    node = getattr(queue, "current_child", None)
    while node is not None and getattr(node, "children", None):
        node = getattr(node, "current_child", None) or node.children[-1]
        if node is not None and not getattr(node, "children", None):
            break
    return str(getattr(node, "name", "working")) if node is not None else "working"


class SimWorld:
    """What is built on the simulated table, a clock in cycles, and the simulated crew."""

    def __init__(self, design: Design, crew: Any) -> None:
        self.design = design
        self.crew = crew
        self.built: set[str] = set()
        self.cycle = 0
        self.rng = random.Random(crew.seed)
        self.confirm: Callable[..., Any] | None = None  # bound to the loop's confirm()
        self.executor: ExecutionAdapter | None = None
        self.crew_installs: list[str] = []
        self._prereq = {c.component_id: set(c.topology.prerequisites) for c in design.components}

    def clock(self) -> float:
        """Virtual cobots' time, in loop cycles (actions last `durations_cycles`)."""
        return float(self.cycle)

    def built_now(self) -> set[str]:
        """The installed source of the sim camera."""
        return set(self.built)

    def restore(self, installed: set[str]) -> None:
        """After a restart the table holds what the store last knew was installed."""
        self.built = set(installed)

    def robot_installed(self, component_id: str) -> None:
        """A virtual cobot finished installing a member."""
        self.built.add(component_id)

    def before_cycle(self, cycle: int) -> None:
        """Advance the clock; every `install_every` cycles a crew member installs a member."""
        self.cycle = cycle
        if not self.crew.enabled or cycle % self.crew.install_every:
            return
        busy = set(self.executor.executor.busy().values()) if self.executor else set()
        choices = sorted(c for c, pre in self._prereq.items()
                         if c not in self.built and pre <= self.built and c not in busy)
        if not choices:
            return
        cid = self.rng.choice(choices)
        self.built.add(cid)
        self.crew_installs.append(cid)
        log.info("simulated crew installed %s", cid)
        if self.confirm is not None and self.rng.random() < self.crew.confirm_share:
            self.confirm(cid, "installed", f"crew-{uuid.uuid4().hex[:16]}", "sim-crew")


def _fault(health: dict[str, Any]) -> str:
    """Why a robot is not ok, in the crew's words: its error, or the hold it waits in."""
    if health.get("error"):
        return str(health["error"])
    if health.get("held"):
        return f"held ({health['held']}): waiting for the crew"
    return "not answering"
