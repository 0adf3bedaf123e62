"""People per robot workspace: planner start-up and one cycle's update with a person present.

The scalable team (3 robots) on a generated 1,000-member job, each robot's reach and sweep
from its base pose (`execution.workspace.Workspace`), a person at a new place every cycle.
"""

from __future__ import annotations

import statistics
import time


def main(components: int = 1000, cycles: int = 20) -> None:
    """Print the figures."""
    from appliance.execution.settings import ExecutionSettings
    from appliance.execution.targets import build_targets
    from appliance.execution.workspace import Workspace
    from appliance.planning.capability import Region
    from appliance.planning.planner import Planner
    from appliance.planning.settings import load_team
    from appliance.sim.scenarios import generated_job

    design = generated_job(components, seed=0)
    team = load_team("scalable")
    t0 = time.perf_counter()
    workspace = Workspace(build_targets(design, team, ExecutionSettings()))
    planner = Planner(design, team, workspace=workspace)
    start = time.perf_counter() - t0
    x0, y0, x1, y1 = design.extent()
    planner.update(set())
    times, first = [], 0.0
    for k in range(cycles):
        x = x0 + (x1 - x0) * k / cycles
        person = Region(x, y0 - 12, x + 20, y0 + 15)  # at the south edge, moving along it
        t = time.perf_counter()
        plan = planner.update(set(), occupancy=[person])
        times.append(time.perf_counter() - t)
        first = first or times[-1]
    name = f"people_{len(team.robots)}_robots_{components}_components"
    print(f"{name}_planner_start: {start * 1000:.0f} ms (target: informational)")
    print(f"{name}_update_first: {first * 1000:.1f} ms (sweeps computed; target: informational)")
    print(f"{name}_update_median: {statistics.median(times[1:]) * 1000:.1f} ms "
          f"(a person at a new place each cycle; target <= 50 ms of the 500 ms cycle); "
          f"{len(plan.waiting)} robot-region waits in the last plan")


if __name__ == "__main__":
    main()
