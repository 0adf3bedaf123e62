"""Task-level closed-loop simulation of Algorithm 1: one cycle per iteration.

Each iteration: state update (the simulated frame, perceived without error), event detection,
frontier and plan update, behaviour-tree update, one tick of every tree. Virtual cobots count
time in cycles; people act on the frame between iterations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from appliance.design.model import Design
from appliance.execution.behaviours import CobotAction
from appliance.execution.executor import Executor
from appliance.execution.safety.monitor import AcknowledgeRefused
from appliance.execution.virtual import VirtualCobot
from appliance.planning.actions import ActionDurations, ActionModel
from appliance.planning.frontier import prerequisites_of
from appliance.planning.planner import Planner, workload_deviation
from appliance.planning.settings import TeamSettings
from appliance.sim.humans import HumanPolicy, Intervention, World
from appliance.state.events import RobotFailure, detect_event


@dataclass
class EpisodeResult:
    """The metrics of one simulated assembly."""

    cycles: int
    completed: bool
    plan_times_ms: list[float] = field(default_factory=list)
    edit_distances: list[int] = field(default_factory=list)  # replanning iterations only
    deviations: list[float] = field(default_factory=list)  # every planning iteration
    cumulative_deviations: list[float] = field(default_factory=list)  # on installs so far
    interventions: list[Intervention] = field(default_factory=list)
    robot_failures: int = 0
    trace: list[dict[str, str | None]] = field(default_factory=list)  # per cycle: robot -> task
    replan_cycles: list[int] = field(default_factory=list)
    # every task taken from robots already working on it: (why, robot-cycles lost, of them recovery)
    disruptions: list[tuple[str, int, int]] = field(default_factory=list)

    def lost(self, why: str) -> list[int]:
        """Robot-cycles lost by each disruption of one kind ('reassigned' or 'cancelled')."""
        return [cost for kind, cost, _ in self.disruptions if kind == why]

    def recovering(self, why: str) -> list[int]:
        """Of those, the robot-cycles spent on Let-go / Put-Back and Retreat."""
        return [rec for kind, _, rec in self.disruptions if kind == why]

    @property
    def mean_edit_distance(self) -> float:
        """Eq. 4: mean d(P_t, P_{t-1}) over iterations with E_t != None (0 when none)."""
        d = self.edit_distances
        return sum(d) / len(d) if d else 0.0

    @property
    def mean_deviation(self) -> float:
        """Eq. 5 averaged over all planning iterations."""
        d = self.deviations
        return sum(d) / len(d) if d else 0.0

    @property
    def mean_cumulative_deviation(self) -> float:
        """Eq. 5 with n_j^t = members robot j has installed so far, averaged over iterations."""
        d = self.cumulative_deviations
        return sum(d) / len(d) if d else 0.0

    @property
    def mean_plan_time_ms(self) -> float:
        """Planning computation per iteration (frontier and plan update), ms."""
        d = self.plan_times_ms
        return sum(d) / len(d) if d else 0.0


def run_episode(
    design: Design,
    team: TeamSettings,
    policy: HumanPolicy,
    method: str = "minimal_change",
    durations: ActionDurations | None = None,
    failure_rate: float = 0.0,
    seed: int = 0,
    max_cycles: int = 5000,
    record: bool = False,
) -> EpisodeResult:
    """Run Algorithm 1 until the perceived state shows every member installed."""
    cycle = [0.0]

    def clock() -> float:
        return cycle[0]

    drivers = {
        r.name: VirtualCobot(r.name, durations, clock, failure_rate, seed) for r in team.robots
    }
    executor = Executor(drivers, design)
    planner = Planner(design, team, method, ActionModel(durations), seed)
    world = World(
        prerequisites_of(design),
        {c.component_id: c.mass for c in design.components},
        {c.component_id: c.type for c in design.components},
    )
    model = ActionModel(durations)
    since: dict[str, tuple[str, int]] = {}  # robot -> (task it works on, first cycle on it)
    every = frozenset(design.ids())
    robots = planner.robots
    result = EpisodeResult(cycles=0, completed=False)
    prev_uninstalled: frozenset[str] = every  # U_{-1} = V
    expected: set[str] = set()
    failures: list[RobotFailure] = []
    installs = dict.fromkeys(robots, 0)
    t = 0
    while t < max_cycles:
        installed = frozenset(world.installed)  # state update: O_t -> I_t, U_t
        uninstalled = every - installed
        if not uninstalled:
            result.completed = True
            break
        event = detect_event(
            prev_uninstalled, uninstalled, expected, failures, planner.plan.assignments
        )
        progress = {r: (task, model.task_cycles(len(planner.plan.assignments.get(task, ())) > 1) - (t - first))
                    for r, (task, first) in since.items()}
        start = time.perf_counter()
        plan = planner.update(installed, event, working=progress)
        result.plan_times_ms.append((time.perf_counter() - start) * 1e3)
        if event is not None:
            result.edit_distances.append(plan.edit_distance)
            result.replan_cycles.append(t)
        result.deviations.append(workload_deviation(plan, robots))
        recovering = len(executor.recoveries)
        update = executor.update(plan)
        recovery = _recovery_motions(executor, executor.recoveries[recovering:])
        for cid in update.cancelled:
            why = "reassigned" if cid in plan.assignments else "cancelled"
            on = [(robot, first) for robot, (task, first) in since.items() if task == cid]
            # the work spent on it plus the recovery the executor built
            back = sum(model.motions_cycles(recovery.get((robot, cid), ())) for robot, _ in on)
            cost = back + sum(t - first for _, first in on)
            if cost:
                result.disruptions.append((why, cost, back))
        dropped = {r: len(q.preempted) for r, q in executor.queues.items()}
        report = executor.tick()
        for cid in sorted(executor.frozen):  # the simulated crew acknowledges a held co-lift:
            try:  # the coalition lowers it together (the virtual robots clear by themselves)
                executor.resolve(cid, "lower_together", "simulated crew")
            except AcknowledgeRefused:
                pass
        for robot, queue in executor.queues.items():  # travel dropped for a more urgent task
            for cid in queue.preempted[dropped[robot]:]:
                task, first = since.get(robot, ("", t))
                if task == cid and t > first:
                    result.disruptions.append(("preempted", t - first, 0))
        cycle[0] += 1.0
        expected = {c.component_id for c in report.completed}
        for done in report.completed:
            for robot in done.robots:
                installs[robot] += 1
        result.cumulative_deviations.append(_std(list(installs.values())))
        failures = report.failures
        result.robot_failures += len(failures)
        world.installed |= expected
        working = executor.busy()
        since = {r: since[r] if since.get(r, ("", 0))[0] == c else (c, t)
                 for r, c in working.items() if c is not None}
        if record:
            result.trace.append(dict(working))
            for done in report.completed:
                for robot in done.robots:
                    result.trace[-1][robot] = done.component_id
        busy = [c for c in working.values() if c is not None]
        act = policy.act(t, world, plan.assignments, busy)
        if act is not None:
            result.interventions.append(act)
            if act.kind == "install":
                world.installed.add(act.component_id)
            else:
                world.installed.discard(act.component_id)
        prev_uninstalled = uninstalled
        t += 1
    result.cycles = t
    return result


def _recovery_motions(executor: Executor, built: list[tuple[str, str]]) -> dict[tuple[str, str], tuple[str, ...]]:
    """(robot, member) -> the motion kinds of the recovery subtree just built for it."""
    out: dict[tuple[str, str], tuple[str, ...]] = {}
    for robot, cid in built:
        for rec in executor.queues[robot].recoveries:
            if rec.ctx.component_id == cid:
                out[(robot, cid)] = tuple(c.motion.kind for c in rec.children if isinstance(c, CobotAction))
    return out


def _std(values: list[int]) -> float:
    mean = sum(values) / len(values)
    return (sum((v - mean) ** 2 for v in values) / len(values)) ** 0.5
