"""The minimum-makespan schedule with no intervention (OR-Tools CP-SAT), for `plan optimal`.

The same action model as the simulator (planning.actions): a task alone is Move, Pick,
Install; in a coalition each member does its own Move and Co-Pick, waits holding the member
until every partner has arrived, then all Co-Install together. Starting one member early
never ends the task sooner (it only holds that robot longer), so coalition members start
together without loss of optimality. A dependent task can start `lag` cycles after its last
prerequisite is installed; one task per robot at a time; a coalition is any
inclusion-minimal set of robots that reach the member, have a tool for its type and carry
its mass together. The loop ends the cycle after the last install is seen, so
cycles = makespan + lag, directly comparable with `plan simulate`.

Formulation: time-indexed (one Boolean per task, coalition kind and start cycle), robots
that are interchangeable (same payload, same reach and tools) pooled into one capacity,
precedence with lags in its disaggregated form, the horizon from a list schedule. Robots
are given to the tasks afterwards, in start order, from the free ones of each pool.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

from appliance.design.model import Design
from appliance.planning import PlanningError
from appliance.planning.actions import ActionModel
from appliance.planning.capability import Capability, Coalition
from appliance.planning.frontier import critical_path_lengths, prerequisites_of
from appliance.planning.settings import TeamSettings

MAX_OPTIONS = 64  # coalitions considered per task (teams are small)


class OptimalError(PlanningError):
    """No schedule: OR-Tools missing, a member no coalition can install, or no answer in time."""


@dataclass(frozen=True)
class Scheduled:
    """One task in the schedule: coalition, each member's first cycle, install window."""

    component_id: str
    coalition: tuple[str, ...]
    starts: Mapping[str, int]  # robot -> cycle its Move starts
    install_start: int
    end: int  # cycle the install finishes (the member is seen at end + lag)


@dataclass
class Schedule:
    """A minimum-makespan schedule (or the best found, with the solver's bound)."""

    team: str
    cycles: int  # comparable with simulated cycles: makespan + perception lag
    lower_bound: int
    optimal: bool
    solve_s: float
    tasks: list[Scheduled] = field(default_factory=list)

    def robot_sequence(self, robot: str) -> list[str]:
        """The tasks one robot takes part in, in start order."""
        mine = [t for t in self.tasks if robot in t.coalition]
        return [t.component_id for t in sorted(mine, key=lambda t: (t.starts[robot], t.end))]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready form."""
        robots = sorted({r for t in self.tasks for r in t.coalition})
        return {
            "team": self.team,
            "cycles": self.cycles,
            "lower_bound": self.lower_bound,
            "optimal": self.optimal,
            "solve_s": round(self.solve_s, 3),
            "tasks": [
                {
                    "component_id": t.component_id,
                    "robots": list(t.coalition),
                    "starts": dict(t.starts),
                    "install_start": t.install_start,
                    "end": t.end,
                }
                for t in sorted(self.tasks, key=lambda t: (min(t.starts.values()), t.component_id))
            ],
            "robots": {r: self.robot_sequence(r) for r in robots},
        }


def minimal_coalitions(cap: Capability, cid: str) -> list[Coalition]:
    """Inclusion-minimal robot sets that can install the member (payload sum >= mass)."""
    members = cap.eligible[cid]
    mass = cap.mass[cid]
    found: list[Coalition] = []
    for size in range(1, len(members) + 1):
        for combo in combinations(members, size):
            group = frozenset(combo)
            if any(f <= group for f in found):
                continue
            if sum(cap.payload[r] for r in group) >= mass:
                found.append(group)
                if len(found) >= MAX_OPTIONS:
                    return found
    return found


@dataclass(frozen=True)
class _Problem:
    """The scheduling instance: tasks, coalition kinds per task, pools of alike robots."""

    order: tuple[str, ...]  # prerequisites before their dependents
    prereq: Mapping[str, tuple[str, ...]]
    dependents: Mapping[str, tuple[str, ...]]
    kinds: Mapping[str, tuple[tuple[int, ...], ...]]  # per task: robots needed from each pool
    duration: Mapping[tuple[str, int], int]
    pools: tuple[tuple[str, ...], ...]
    lag: int


def _problem(design: Design, team: TeamSettings, model: ActionModel) -> _Problem:
    cap = Capability(design, team)
    prereq = prerequisites_of(design)
    depth = critical_path_lengths(prereq)  # also rejects cycles
    order = tuple(sorted(prereq, key=lambda c: -depth[c]))
    signature: dict[str, tuple[Any, ...]] = {
        r: (cap.payload[r], tuple(c for c in prereq if r in cap.eligible_set[c])) for r in cap.robots
    }
    groups: dict[tuple[Any, ...], list[str]] = {}
    for r in cap.robots:
        groups.setdefault(signature[r], []).append(r)
    pools = tuple(tuple(g) for g in groups.values())
    pool_of = {r: i for i, g in enumerate(pools) for r in g}
    kinds: dict[str, tuple[tuple[int, ...], ...]] = {}
    duration: dict[tuple[str, int], int] = {}
    missing = []
    for cid in prereq:
        seen: list[tuple[int, ...]] = []
        for group in minimal_coalitions(cap, cid):
            need = [0] * len(pools)
            for r in group:
                need[pool_of[r]] += 1
            if tuple(need) not in seen:
                seen.append(tuple(need))
        if not seen:
            missing.append(cid)
        kinds[cid] = tuple(seen)
        for k, need_k in enumerate(seen):
            duration[cid, k] = model.task_cycles(sum(need_k) > 1)
    if missing:
        raise OptimalError(f"team {team.name!r}: no coalition can install {', '.join(sorted(missing)[:3])}")
    dependents: dict[str, list[str]] = {c: [] for c in prereq}
    for cid, pre in prereq.items():
        for p in pre:
            dependents[p].append(cid)
    return _Problem(order, prereq, {c: tuple(d) for c, d in dependents.items()}, kinds, duration,
                    pools, model.lag)


def _list_schedule(pb: _Problem) -> dict[str, tuple[int, int]]:
    """A feasible schedule (task -> kind, start): longest remaining chain first, as early as possible."""
    tail = _tails(pb)
    free = [len(g) for g in pb.pools]
    running: list[tuple[int, str, int]] = []  # end, task, kind
    done: dict[str, int] = {}
    plan: dict[str, tuple[int, int]] = {}
    t = 0
    while len(plan) < len(pb.order):
        for end, cid, k in [x for x in running if x[0] <= t]:
            running.remove((end, cid, k))
            for i, n in enumerate(pb.kinds[cid][k]):
                free[i] += n
        ready = [c for c in pb.order if c not in plan
                 and all(p in done and done[p] + pb.lag <= t for p in pb.prereq[c])]
        for cid in sorted(ready, key=lambda c: -tail[c]):
            for k, need in enumerate(pb.kinds[cid]):
                if all(n <= f for n, f in zip(need, free, strict=True)):
                    plan[cid] = (k, t)
                    done[cid] = t + pb.duration[cid, k]
                    running.append((done[cid], cid, k))
                    for i, n in enumerate(need):
                        free[i] -= n
                    break
        t += 1
    return plan


def _tails(pb: _Problem) -> dict[str, int]:
    """Shortest cycles from a task's start to the end of everything that depends on it."""
    tail: dict[str, int] = {}
    for cid in reversed(pb.order):
        shortest = min(pb.duration[cid, k] for k in range(len(pb.kinds[cid])))
        tail[cid] = shortest + max((pb.lag + tail[d] for d in pb.dependents[cid]), default=0)
    return tail


def _heads(pb: _Problem) -> dict[str, int]:
    """Earliest start cycle of each task (prerequisite chains at their shortest)."""
    head: dict[str, int] = {}
    for cid in pb.order:
        head[cid] = max(
            (head[p] + min(pb.duration[p, k] for k in range(len(pb.kinds[p]))) + pb.lag
             for p in pb.prereq[cid]),
            default=0,
        )
    return head


def optimal_schedule(
    design: Design,
    team: TeamSettings,
    model: ActionModel | None = None,
    time_limit_s: float = 60.0,
    workers: int = 1,
) -> Schedule:
    """Solve the no-intervention assembly to a minimum makespan with CP-SAT."""
    try:
        from ortools.sat.python import cp_model
    except ImportError:
        raise OptimalError(
            "OR-Tools is not installed: pip install 'framewright[optimal]' (ortools)"
        ) from None
    model = model or ActionModel()
    pb = _problem(design, team, model)
    began = time.perf_counter()
    greedy = _list_schedule(pb)
    horizon = max(s + pb.duration[c, k] for c, (k, s) in greedy.items())  # makespan bound
    head, tail = _heads(pb), _tails(pb)

    m = cp_model.CpModel()
    y: dict[str, list[tuple[int, int, Any]]] = {}  # task -> (kind, start, literal)
    for cid in pb.order:
        succ = tail[cid] - min(pb.duration[cid, k] for k in range(len(pb.kinds[cid])))
        y[cid] = [
            (k, t, m.new_bool_var(f"y_{cid}_{k}_{t}"))
            for k in range(len(pb.kinds[cid]))
            for t in range(head[cid], horizon - pb.duration[cid, k] - succ + 1)
        ]
        m.add_exactly_one(v for _, _, v in y[cid])
    for i, pool in enumerate(pb.pools):
        use: dict[int, list[tuple[int, Any]]] = {}
        for cid in pb.order:
            for k, t, v in y[cid]:
                n = pb.kinds[cid][k][i]
                for tau in range(t, t + pb.duration[cid, k]) if n else ():
                    use.setdefault(tau, []).append((n, v))
        for terms in use.values():
            if sum(n for n, _ in terms) > len(pool):
                m.add(sum(n * v for n, v in terms) <= len(pool))
    for cid in pb.order:
        for p in pb.prereq[cid]:
            # started by t  =>  a prerequisite finished by t - lag (for every t)
            for t in sorted({t for _, t, _ in y[cid]}):
                mine = [v for _, s, v in y[cid] if s <= t]
                theirs = [v for k, s, v in y[p] if s + pb.duration[p, k] + pb.lag <= t]
                m.add(sum(mine) <= sum(theirs))
    makespan = m.new_int_var(0, horizon, "makespan")
    for cid in pb.order:
        if not pb.dependents[cid]:
            m.add(sum((t + pb.duration[cid, k]) * v for k, t, v in y[cid]) <= makespan)
    m.minimize(makespan)
    for cid, (k, s) in greedy.items():
        for kk, t, v in y[cid]:
            m.add_hint(v, int(kk == k and t == s))

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = max(0.1, float(time_limit_s) - (time.perf_counter() - began))
    solver.parameters.num_workers = int(workers)
    solver.parameters.linearization_level = 2  # the LP over the time-indexed rows proves the bound
    status = solver.solve(m)
    elapsed = time.perf_counter() - began
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        raise OptimalError(f"team {team.name!r}: no schedule found in {time_limit_s:g} s")
    chosen = {cid: next((k, t) for k, t, v in y[cid] if solver.value(v)) for cid in pb.order}
    tasks = _assign_robots(pb, chosen, model)
    return Schedule(
        team.name,
        int(solver.value(makespan)) + pb.lag,
        int(solver.best_objective_bound) + pb.lag,
        status == cp_model.OPTIMAL,
        elapsed,
        tasks,
    )


def _assign_robots(pb: _Problem, chosen: Mapping[str, tuple[int, int]], model: ActionModel) -> list[Scheduled]:
    """Give each task robots from its pools, in start order (always possible within capacity)."""
    free_at = {r: 0 for g in pb.pools for r in g}
    out = []
    for cid in sorted(chosen, key=lambda c: (chosen[c][1], c)):
        k, start = chosen[cid]
        end = start + pb.duration[cid, k]
        group: list[str] = []
        for i, n in enumerate(pb.kinds[cid][k]):
            idle = sorted((r for r in pb.pools[i] if free_at[r] <= start), key=lambda r: (free_at[r], r))
            if len(idle) < n:
                raise OptimalError(f"internal: pool {i} over capacity at cycle {start}")
            group.extend(idle[:n])
        for r in group:
            free_at[r] = end
        last = model.cycles("co_install" if len(group) > 1 else "install")
        coalition = tuple(sorted(group))
        out.append(Scheduled(cid, coalition, dict.fromkeys(coalition, start), end - last, end))
    return out
