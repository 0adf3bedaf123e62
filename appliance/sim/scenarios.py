"""The paper's planning scenarios S1-S7 (Table II) and how to run them (Table IV)."""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from appliance.design.model import Design
from appliance.planning.actions import ActionDurations, ActionModel
from appliance.planning.capability import Capability
from appliance.planning.frontier import critical_path_lengths, prerequisites_of
from appliance.planning.settings import TeamSettings, load_team
from appliance.sim.humans import HumanSettings, make_policy
from appliance.sim.metrics import ScenarioRow, summarise
from appliance.sim.taskloop import EpisodeResult, run_episode


def _default_humans() -> dict[str, HumanSettings]:
    """The people of the experiment (stated with every table; see HumanSettings.describe)."""
    return {
        # help that mostly installs, as on site: 9 installs to 1 removal, members no robot works on
        "random": HumanSettings(rate=0.3, budget=12, install_share=0.9, install_from="idle"),
        "adversarial": HumanSettings(rate=0.3, budget=16),
        "cooperative": HumanSettings(rate=0.3, budget=1000),
    }


class SimulationSettings(BaseModel):
    """The action model and the people of the task-level simulation."""

    model_config = ConfigDict(extra="forbid")

    durations: ActionDurations = Field(
        default_factory=ActionDurations, description="cycles per action (Move, Pick, ...)"
    )
    failure_rate: float = Field(0.0, ge=0, le=1, description="chance that a cobot action fails")
    max_cycles: int = Field(5000, ge=10, le=1_000_000, description="a run stops here")
    humans: dict[str, HumanSettings] = Field(
        default_factory=_default_humans, description="per policy: rate, budget, start"
    )


@dataclass(frozen=True)
class Scenario:
    """One row of Table II."""

    id: str
    team: str
    policy: str
    method: str


SCENARIOS: dict[str, Scenario] = {
    s.id: s
    for s in (
        Scenario("S1", "homogeneous", "no_intervention", "minimal_change"),
        Scenario("S2", "homogeneous", "random", "minimal_change"),
        Scenario("S3", "heterogeneous", "random", "minimal_change"),
        Scenario("S4", "scalable", "random", "minimal_change"),
        Scenario("S5", "homogeneous", "adversarial", "minimal_change"),
        Scenario("S6", "homogeneous", "adversarial", "full_replanning"),
        Scenario("S7", "homogeneous", "cooperative", "minimal_change"),
    )
}


def cycles_lower_bound(design: Design, team: TeamSettings, durations: ActionDurations) -> int:
    """max(critical path with perception lags, total work / robots) + the cycle the end is seen."""
    model = ActionModel(durations)
    cap = Capability(design, team)
    everyone = frozenset(cap.robots)
    prereq = prerequisites_of(design)
    length: dict[str, int] = {}
    work = 0
    for cid in prereq:
        options = cap.smallest_coalitions(cid, everyone)
        size = len(options[0]) if options else 1
        length[cid] = model.task_cycles(size > 1)
        work += length[cid] * size
    finish: dict[str, int] = {}
    for cid in sorted(prereq, key=critical_path_lengths(prereq).__getitem__, reverse=True):
        finish[cid] = length[cid] + max((finish[p] + model.lag for p in prereq[cid]), default=0)
    critical = max(finish.values())
    return int(math.ceil(max(critical, work / len(cap.robots)))) + model.lag


def run_scenario(
    design: Design,
    scenario_id: str,
    runs: int,
    seed: int,
    settings: SimulationSettings | None = None,
    configs_dir: Path | None = None,
    optimum: int | None = None,
) -> tuple[ScenarioRow, list[EpisodeResult]]:
    """Simulate one scenario `runs` times; seeds are shared across scenarios (paired runs)."""
    settings = settings or SimulationSettings()
    scenario = SCENARIOS[scenario_id]
    team = load_team(scenario.team, configs_dir)
    human = settings.humans.get(scenario.policy, HumanSettings())
    results = []
    for i in range(runs):
        run_seed = seed * 1_000_003 + i
        policy = make_policy(scenario.policy, human, random.Random(run_seed))
        results.append(
            run_episode(
                design,
                team,
                policy,
                scenario.method,
                settings.durations,
                settings.failure_rate,
                run_seed,
                settings.max_cycles,
            )
        )
    bound = cycles_lower_bound(design, team, settings.durations)
    row = summarise(scenario.id, scenario.team, scenario.policy, scenario.method, results, bound,
                    optimum)
    return row, results


def generated_job(components: int, seed: int = 0, walls: int | None = None) -> Design:
    """A synthetic job of several wall-like frames (layered prerequisites), for scale tests."""
    from appliance.design.model import parse_design
    from appliance.design.scm import box_geometry

    rng = random.Random(seed)
    walls = walls or max(1, components // 25)
    per_wall = [components // walls + (1 if w < components % walls else 0) for w in range(walls)]
    comps = []
    for w, count in enumerate(per_wall):
        ids: list[str] = []
        x_base = 260.0 * w
        for i in range(count):
            cid = f"w{w}_m{i}"
            if i == 0:
                pre: list[str] = []
                mass, box = 14.6, (x_base, 0.0, x_base + 240.0, 1.5)
            elif i == count - 1 and count > 2:
                pre = ids[1:]
                mass, box = 14.6, (x_base, 94.0, x_base + 240.0, 95.5)
            else:
                earlier = ids[1:i]
                pre = [ids[0]] + rng.sample(earlier, min(len(earlier), rng.randint(0, 2)))
                x = x_base + rng.uniform(0, 238)
                mass, box = rng.choice((1.46, 3.1, 3.61, 5.64, 5.83)), (x, 1.5, x + 1.5, 94.0)
            comps.append({
                "component_id": cid,
                "type": "stud",
                "dxf_entity_id": [cid],
                "geometry": box_geometry(*box),
                "topology": {"prerequisites": sorted(set(pre))},
                "physical": {"mass_kg": mass, "material": "SPF"},
            })
            ids.append(cid)
    data = {"frame_id": f"generated-{components}", "wall_name": "generated", "components": comps}
    return parse_design(data, "<generated>")


def generated_team(robots: int, seed: int = 0) -> TeamSettings:
    """A team of `robots` cobots with payloads between 6 and 15 kg."""
    from appliance.planning.settings import RobotSettings

    rng = random.Random(seed)
    return TeamSettings(
        name=f"generated-{robots}",
        robots=[
            RobotSettings(name=f"cobot_{k + 1}", payload_kg=round(rng.uniform(6.0, 15.0), 1))
            for k in range(robots)
        ],
    )
