"""No-intervention cycles against the exact optimum on walls the planner was not tuned on.

Random walls of tests/design/test_random_walls.py (seeds 5-10 by default) and generated
30-member jobs (seeds 3, 4), each with the three teams of configs/teams. Run:
`python -m tests.bench.run_all --one bench_plan_walls`, or `python -m tests.bench.bench_plan_walls
--walls 0 5 --jobs 1 2` for other walls.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
from pathlib import Path

from appliance.design.importer import import_design
from appliance.planning.optimal import optimal_schedule
from appliance.planning.settings import load_team
from appliance.sim.humans import HumanSettings, make_policy
from appliance.sim.scenarios import generated_job
from appliance.sim.taskloop import run_episode
from tests.design.helpers import draw
from tests.design.test_random_walls import random_wall

TEAMS = ("homogeneous", "heterogeneous", "scalable")


def main(argv: list[str] | None = None) -> None:
    """Print cycles / optimum per wall and team, and how many are within 1.10."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--walls", type=int, nargs=2, default=(5, 11), help="random wall seeds [a, b)")
    parser.add_argument("--jobs", type=int, nargs="*", default=[3, 4], help="generated job seeds")
    parser.add_argument("--time-limit", type=float, default=20.0)
    args = parser.parse_args(argv or [])
    tmp = Path(tempfile.mkdtemp(prefix="plan-walls-"))
    designs = []
    for seed in range(*args.walls):
        spec, style = random_wall(random.Random(seed))
        designs.append((f"wall{seed}", import_design(draw(tmp, spec, style, f"w{seed}.dxf"))))
    designs += [(f"job{s}", generated_job(30, seed=s)) for s in args.jobs]
    within = total = 0
    worst = 0.0
    for name, design in designs:
        for team_name in TEAMS:
            team = load_team(team_name)
            best = optimal_schedule(design, team, time_limit_s=args.time_limit)
            run = run_episode(design, team, make_policy("no_intervention", HumanSettings(), random.Random(0)))
            ratio = run.cycles / best.cycles
            proof = "optimal" if best.optimal else f"not proved, bound {best.lower_bound}"
            print(f"cycles_{name}_{team_name}: {run.cycles} / {best.cycles} = {ratio:.3f} "
                  f"({len(design.components)} members, {proof}; target <= 1.10)")
            total += 1
            within += ratio <= 1.10
            worst = max(worst, ratio)
    print(f"plan_walls_within_1_10: {within}/{total} (target all), worst {worst:.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
