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
    )


HEADER = (
    f"{'ID':<4}{'Team':<15}{'Human':<17}{'Method':<17}{'Cycles':>15}{'Time (ms)':>17}"
    f"{'Edit Distance':>17}{'Workload Dev.':>15}{'Cum. Dev.':>15}{'Bound':>7}"
)


def format_row(row: ScenarioRow) -> str:
    """One line of the table."""
    return (
        f"{row.scenario:<4}{row.team:<15}{row.policy:<17}{row.method:<17}"
        f"{row.cycles.fmt(1):>15}{row.time_ms.fmt(3):>17}{row.edit_distance.fmt(3):>17}"
        f"{row.workload_deviation.fmt(2):>15}{row.cumulative_deviation.fmt(2):>15}"
        f"{row.lower_bound_cycles:>7}"
    )


def format_table(rows: Sequence[ScenarioRow]) -> str:
    """Table IV's form: mean ± spread per scenario."""
    return "\n".join([HEADER, "-" * len(HEADER), *(format_row(r) for r in rows)]) + "\n"
