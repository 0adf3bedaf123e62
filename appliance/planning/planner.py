"""Plan update P_t (eq. 2): minimal-change reassignment (eq. 3) and the full-replanning baseline."""

from __future__ import annotations

import random
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from appliance.design.model import Design
from appliance.planning.actions import ActionModel
from appliance.planning.assign import Remaining, chain_priority, place_new
from appliance.planning.capability import NOBODY, Blocked, Capability, Coalition, Region, Workspace
from appliance.planning.frontier import Frontier, prerequisites_of
from appliance.planning.settings import TeamSettings
from appliance.state.events import DetectEvent

Method = Literal["minimal_change", "full_replanning"]
METHODS: tuple[str, ...] = ("minimal_change", "full_replanning")


@dataclass(frozen=True)
class Plan:
    """P_t: a coalition Gamma_i for every feasible task of T_t, and why the others are not."""

    t: int
    assignments: Mapping[str, Coalition]
    order: Mapping[str, int]
    frontier: frozenset[str]
    infeasible: Mapping[str, str] = field(default_factory=dict)
    replanned: bool = False
    edit_distance: int = 0
    #: (robot, person's region, frontier tasks it keeps the robot from): the robot waits or works elsewhere
    waiting: tuple[tuple[str, Region, tuple[str, ...]], ...] = ()
    #: the chain of work, not the amount, bounds the rest: a robot still travelling for a task
    #: turns to a better-ordered one of its own (assignments unchanged; the travel is lost)
    preempt: bool = False

    def workload(self, robots: Iterable[str]) -> dict[str, int]:
        """n_j^t: how many tasks of this plan each robot takes part in."""
        load = {r: 0 for r in robots}
        for coalition in self.assignments.values():
            for r in coalition:
                load[r] = load.get(r, 0) + 1
        return load

    def tasks_of(self, robot: str) -> list[str]:
        """The robot's tasks in execution order."""
        mine = [cid for cid, co in self.assignments.items() if robot in co]
        return sorted(mine, key=self.order.__getitem__)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready form (tasks in execution order)."""
        tasks = sorted(self.assignments, key=self.order.__getitem__)
        return {
            "t": self.t,
            "replanned": self.replanned,
            "preempt": self.preempt,
            "edit_distance": self.edit_distance,
            "frontier": sorted(self.frontier),
            "assignments": [
                {"component_id": c, "robots": sorted(self.assignments[c]), "order": self.order[c]}
                for c in tasks
            ],
            "infeasible": [{"component_id": c, "reason": r} for c, r in sorted(self.infeasible.items())],
            "waiting": [{"robot": r, "region": [g.x0, g.y0, g.x1, g.y1], "components": list(c),
                         "idle": not self.tasks_of(r)} for r, g, c in self.waiting],
        }


EMPTY_PLAN = Plan(t=-1, assignments={}, order={}, frontier=frozenset())


def edit_distance(new: Plan, old: Plan) -> int:
    """d(P_t, P_{t-1}) (eq. 3): tasks admissible in both whose coalition changed."""
    common = new.frontier & old.frontier
    empty: Coalition = frozenset()
    return sum(
        1 for cid in common if new.assignments.get(cid, empty) != old.assignments.get(cid, empty)
    )


def workload_deviation(plan: Plan, robots: Iterable[str]) -> float:
    """sigma_n^t (eq. 5): population standard deviation of the robots' task counts."""
    counts = list(plan.workload(robots).values())
    if not counts:
        return 0.0
    mean = sum(counts) / len(counts)
    return (sum((n - mean) ** 2 for n in counts) / len(counts)) ** 0.5


class Planner:
    """Keeps T_t and P_t across iterations of Algorithm 1."""

    def __init__(
        self,
        design: Design,
        team: TeamSettings,
        method: str = "minimal_change",
        model: ActionModel | None = None,
        seed: int = 0,
        workspace: Workspace | None = None,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown planning method {method!r}; use one of {METHODS}")
        self.method = method
        self.team = team
        self.robots = tuple(r.name for r in team.robots)
        self.capability = Capability(design, team, workspace)
        self.model = model or ActionModel()
        prereq = prerequisites_of(design)
        self.frontier = Frontier(prereq)
        cap, everyone = self.capability, frozenset(self.robots)

        def size(cid: str) -> int:
            options = cap.smallest_coalitions(cid, everyone)
            return len(options[0]) if options else 1

        def coop(cid: str) -> bool:
            return size(cid) > 1

        # Tasks that open the longest chains of work go first (assign.chain_priority).
        self.priority = chain_priority(prereq, cap.mass, coop, self.model)
        # how many members cannot be installed without this robot (kept free for them on ties)
        self.scarcity = {
            r: sum(1 for c in prereq if all(r in co for co in cap.smallest_coalitions(c, everyone)))
            for r in self.robots
        }
        # full replanning starts from nothing each time: equally good robots are drawn at random
        self._rng = random.Random(seed) if method == "full_replanning" else None
        self.bound = Remaining(prereq, self.priority, size, self.model)
        ranked = sorted(prereq, key=self.priority.__getitem__)
        self.rank = {cid: i for i, cid in enumerate(ranked)}
        self.plan: Plan = EMPTY_PLAN
        self.t = -1
        self._blocked: Blocked = NOBODY
        self._available = frozenset(self.robots)

    def update(
        self,
        installed: Iterable[str],
        event: DetectEvent | None = None,
        *,
        occupancy: Iterable[str | Region] = (),
        unavailable: Iterable[str] = (),
        working: Mapping[str, tuple[str, float]] | None = None,
        held: Iterable[str] = (),
    ) -> Plan:
        """P_t from I_t and E_t; people (zone names or regions) and robots out of service.

        working: robot -> (task it is on, cycles it still needs), from the executor; used to
        place new tasks (a robot about to finish gets the next one) and to let a task under
        way finish when a person comes near (only the robot's next tasks wait for them).
        """
        self.t += 1
        delta = self.frontier.update(installed, held)  # held: misplaced, not to build on
        blocked = self.capability.blocked(self.capability.zone_regions(occupancy))
        available = frozenset(self.robots) - frozenset(unavailable)
        prev = self.plan
        if (
            prev is not EMPTY_PLAN
            and not delta
            and event is None
            and blocked == self._blocked
            and available == self._available
        ):
            return prev  # eq. 2, E_t = None: P_t = P_{t-1}
        same_feasibility = blocked == self._blocked and available == self._available
        self._blocked, self._available = blocked, available
        frontier = self.frontier.snapshot()
        replan = event is not None
        # full replanning re-solves from scratch on every change: nothing kept, no progress known
        fresh = self.method == "full_replanning"
        kept: dict[str, Coalition] = {}
        going = {(r, c) for r, (c, _) in (working or {}).items()}  # tasks under way
        if not fresh:
            cap = self.capability
            for cid, coalition in prev.assignments.items():
                if cid not in frontier:
                    continue
                # Capabilities are static: with the same people and robots, P_{t-1} stays feasible.
                if same_feasibility or (
                    not {r for r in coalition & blocked.robots(cid) if (r, cid) not in going}
                    and cap.feasible(cid, coalition, available)
                ):
                    kept[cid] = coalition
        if fresh:
            working = None
        assignments, infeasible = self._assign(frontier, kept, blocked, available, working or {})
        order = {cid: self.rank[cid] for cid in assignments}
        empty: Coalition = frozenset()
        changed = sum(
            1
            for cid in frontier & prev.frontier
            if assignments.get(cid, empty) != prev.assignments.get(cid, empty)
        )
        preempt = self.bound.chain_bound(frontier, self.frontier.installed, len(available))
        plan = Plan(self.t, assignments, order, frontier, infeasible, replan, changed,
                    tuple(blocked.waits(frontier, going)), preempt)
        self.plan = plan
        return plan

    def _assign(
        self,
        frontier: frozenset[str],
        kept: dict[str, Coalition],
        blocked: Blocked,
        available: frozenset[str],
        working: Mapping[str, tuple[str, float]],
    ) -> tuple[dict[str, Coalition], dict[str, str]]:
        """Keep `kept`; give every other task the smallest feasible coalition that starts it first."""
        assignments = dict(kept)
        infeasible: dict[str, str] = {}
        cap = self.capability
        choices: dict[str, tuple[Coalition, ...]] = {}
        for cid in frontier:
            if cid in kept:
                continue
            options = cap.smallest_coalitions(cid, available - blocked.robots(cid))
            if options:
                choices[cid] = options
            else:
                infeasible[cid] = cap.why_infeasible(cid, available, blocked)
        model = self.model
        rng = self._rng if not kept else None
        assignments.update(place_new(kept, choices, self.priority,
                                     lambda co: model.task_cycles(len(co) > 1), self.robots,
                                     working, self.scarcity, rng))
        return assignments, infeasible
