"""Planning benchmarks: time per planning iteration, cycles against the lower bound."""

from __future__ import annotations

import random
import statistics

from appliance.planning.actions import ActionDurations, ActionModel
from appliance.planning.optimal import optimal_schedule
from appliance.planning.settings import load_team
from appliance.sim.humans import HumanSettings, make_policy
from appliance.sim.scenarios import cycles_lower_bound, generated_job, generated_team, run_scenario
from appliance.sim.taskloop import run_episode


def _reference_design():  # type: ignore[no-untyped-def]
    try:
        from appliance.config import CONFIGS_DIR
        from appliance.design.importer import import_design

        return import_design(CONFIGS_DIR / "designs" / "reference-frame.dxf"), "imported DXF"
    except ImportError:  # the importer has not landed yet
        from tests.fixtures.reference_frame import provisional_design

        return provisional_design(), "reference table"


def main() -> None:
    """Print the planning figures."""
    design, source = _reference_design()
    times: list[float] = []
    for sid in ("S1", "S2", "S5", "S7"):
        _, results = run_scenario(design, sid, runs=30, seed=0)
        for r in results:
            times.extend(r.plan_times_ms)
    print(f"design: {design.frame_id} ({source}), {len(times)} planning iterations (S1, S2, S5, S7 x 30 runs)")
    print(f"plan_time_27_median: {statistics.median(times):.4f} ms (target <= 0.03)")
    print(f"plan_time_27_mean: {statistics.fmean(times):.4f} ms (paper 0.00-0.04)")
    print(f"plan_time_27_p95: {sorted(times)[int(0.95 * len(times))]:.4f} ms (info)")

    job = generated_job(1000, seed=0)
    team = generated_team(10, seed=0)
    policy = make_policy("random", HumanSettings(rate=0.1, budget=40), random.Random(0))
    big = run_episode(job, team, policy, seed=0)
    bt = big.plan_times_ms
    print(f"plan_time_1000x10_median: {statistics.median(bt):.3f} ms (target < 5)")
    print(f"plan_time_1000x10_p95: {sorted(bt)[int(0.95 * len(bt))]:.3f} ms (info)")
    print(f"plan_time_1000x10_max: {max(bt):.3f} ms (info, first plan of the job)")
    print(f"edit_distance_1000x10_mean: {big.mean_edit_distance:.3f} (target 0.000)")

    durations = ActionDurations()
    for name in ("homogeneous", "heterogeneous", "scalable"):
        team_r = load_team(name)
        run = run_episode(design, team_r, make_policy("no_intervention", HumanSettings(), random.Random(0)))
        best = optimal_schedule(design, team_r, ActionModel(durations), time_limit_s=60)
        proof = "optimal" if best.optimal else f"not proved, bound {best.lower_bound}"
        print(f"optimal_{name}_27_solve: {best.solve_s:.2f} s (target < 60 on one core; {proof})")
        print(f"cycles_{name}_27: {run.cycles} cycles, optimum {best.cycles}, ratio "
              f"{run.cycles / best.cycles:.3f} (target <= 1.10)")
    bound = cycles_lower_bound(job, team, durations)
    print(f"cycles_1000x10: {big.cycles} cycles with {len(big.interventions)} random interventions "
          f"(lower bound {bound}, ratio {big.cycles / bound:.2f})")


if __name__ == "__main__":
    main()
