"""Metrics of the planning experiment (Table IV): cycles, time, edit distance, workload deviation."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from appliance.sim.taskloop import EpisodeResult


@dataclass(frozen=True)
class Stat:
    """Mean and spread (sample standard deviation) over runs."""

    mean: float
    std: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Stat:
        """Summarise values (std 0 for fewer than two)."""
        if not values:
            return cls(0.0, 0.0)
        std = statistics.stdev(values) if len(values) > 1 else 0.0
        return cls(statistics.fmean(values), std)

    def fmt(self, digits: int) -> str:
        """'mean ± std' with the given decimals."""
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"


@dataclass(frozen=True)
class ScenarioRow:
    """One row of Table IV over `runs` simulated assemblies."""

    scenario: str
    team: str
    policy: str
    method: str
    runs: int
    completed: float
    cycles: Stat
    time_ms: Stat
    edit_distance: Stat
    workload_deviation: Stat
    cumulative_deviation: Stat
    interventions: Stat
    replanning_iterations: Stat
    lower_bound_cycles: int
    optimum_cycles: int | None  # `plan optimal` for the team (None: not computed)
    reassigned_in_motion: Stat  # per run: tasks moved to another coalition while being worked on
    reassignment_cost: Stat  # robot-cycles lost by each such reassignment (all runs pooled)
    reassignment_recovery: Stat  # of those, robot-cycles of Let-go / Put-Back + Retreat
    preempted_travel: Stat  # per run: travels a robot dropped for a more urgent task of its own
    preemption_cost: Stat  # robot-cycles of travel each one lost
    cancelled_in_motion: Stat  # per run: tasks dropped (member put in or support taken) while worked on
    cancellation_cost: Stat  # robot-cycles lost by each such cancellation

    @property
    def over_optimum(self) -> float | None:
        """Mean cycles over the optimum (1.00 = as fast as the exact schedule)."""
        return self.cycles.mean / self.optimum_cycles if self.optimum_cycles else None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready form."""
        return asdict(self)


def summarise(
    scenario: str,
    team: str,
    policy: str,
    method: str,
    results: Sequence[EpisodeResult],
    lower_bound: int,
    optimum: int | None = None,
) -> ScenarioRow:
    """Aggregate episode results into one table row."""
    return ScenarioRow(
        scenario=scenario,
        team=team,
        policy=policy,
        method=method,
        runs=len(results),
        completed=sum(r.completed for r in results) / max(len(results), 1),
        cycles=Stat.of([r.cycles for r in results]),
        time_ms=Stat.of([r.mean_plan_time_ms for r in results]),
        edit_distance=Stat.of([r.mean_edit_distance for r in results]),
        workload_deviation=Stat.of([r.mean_deviation for r in results]),
        cumulative_deviation=Stat.of([r.mean_cumulative_deviation for r in results]),
        interventions=Stat.of([len(r.interventions) for r in results]),
        replanning_iterations=Stat.of([len(r.edit_distances) for r in results]),
        lower_bound_cycles=lower_bound,
        optimum_cycles=optimum,
        reassigned_in_motion=Stat.of([len(r.lost("reassigned")) for r in results]),
        reassignment_cost=Stat.of([c for r in results for c in r.lost("reassigned")]),
        reassignment_recovery=Stat.of([c for r in results for c in r.recovering("reassigned")]),
        preempted_travel=Stat.of([len(r.lost("preempted")) for r in results]),
        preemption_cost=Stat.of([c for r in results for c in r.lost("preempted")]),
        cancelled_in_motion=Stat.of([len(r.lost("cancelled")) for r in results]),
        cancellation_cost=Stat.of([c for r in results for c in r.lost("cancelled")]),
    )


HEADER = (
    f"{'ID':<4}{'Team':<14}{'Human':<16}{'Method':<16}{'Cycles':>13}{'xOpt':>6}{'Opt':>5}"
    f"{'Time (ms)':>15}{'Edit Dist.':>15}{'Workload Dev.':>14}{'Cum. Dev.':>12}"
    f"{'Moved busy':>11}{'Cost each':>11}"
)


def format_row(row: ScenarioRow) -> str:
    """One line of the table."""
    ratio = f"{row.over_optimum:.2f}" if row.over_optimum is not None else "-"
    opt = str(row.optimum_cycles) if row.optimum_cycles else "-"
    cost = f"{row.reassignment_cost.mean:.1f}" if row.reassigned_in_motion.mean else "-"
    return (
        f"{row.scenario:<4}{row.team:<14}{row.policy:<16}{row.method:<16}"
        f"{row.cycles.fmt(1):>13}{ratio:>6}{opt:>5}{row.time_ms.fmt(3):>15}"
        f"{row.edit_distance.fmt(3):>15}{row.workload_deviation.fmt(2):>14}"
        f"{row.cumulative_deviation.fmt(2):>12}{row.reassigned_in_motion.mean:>11.2f}{cost:>11}"
    )


def format_moves(row: ScenarioRow) -> str:
    """One line on what taking tasks from working robots cost in this scenario ('' if none)."""
    moved, cost, back = row.reassigned_in_motion, row.reassignment_cost, row.reassignment_recovery
    parts = []
    if moved.mean:
        parts.append(f"{moved.mean:.1f} tasks per run taken from robots working on them, "
                     f"{cost.mean:.2f} robot-cycles lost each ({cost.mean - back.mean:.2f} work "
                     f"done, {back.mean:.2f} Let-go/Put-Back + Retreat), "
                     f"{moved.mean * cost.mean:.1f} per run")
    dropped = row.preempted_travel
    if dropped.mean:
        parts.append(f"{dropped.mean:.2f} travels per run dropped for a more urgent task of the "
                     f"same robot, {row.preemption_cost.mean:.2f} robot-cycles each")
    return f"{row.scenario}: " + "; ".join(parts) if parts else ""


def format_table(rows: Sequence[ScenarioRow]) -> str:
    """Table IV's form: mean ± spread per scenario."""
    return "\n".join([HEADER, "-" * len(HEADER), *(format_row(r) for r in rows)]) + "\n"
