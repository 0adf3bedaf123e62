"""`plan optimal`: CP-SAT's minimum makespan equals brute force; the schedule is feasible."""

from __future__ import annotations

import json
import random
import sys
from itertools import permutations, product

import pytest

from appliance.design.model import Design, save_design
from appliance.planning.actions import ActionDurations, ActionModel
from appliance.planning.capability import Capability
from appliance.planning.frontier import prerequisites_of
from appliance.planning.optimal import Schedule, minimal_coalitions, optimal_schedule
from appliance.planning.settings import TeamSettings
from tests.planning.builders import make_design, make_team

pytest.importorskip("ortools")


def _brute_force_cycles(design: Design, team: TeamSettings, model: ActionModel) -> int:
    """Every coalition choice x every precedence-feasible order, placed as early as possible.

    The serial schedule of all task orders contains an optimal schedule (active schedules
    dominate for the makespan), here with every robot's own timeline and the perception lag.
    """
    cap = Capability(design, team)
    prereq = prerequisites_of(design)
    ids = sorted(prereq)
    options = [minimal_coalitions(cap, cid) for cid in ids]
    best: int | None = None
    for order in permutations(ids):
        if any(order.index(p) > i for i, c in enumerate(order) for p in prereq[c]):
            continue
        for choice in product(*options):
            group = dict(zip(ids, choice, strict=True))
            busy: dict[str, list[tuple[int, int]]] = {r: [] for r in cap.robots}
            end: dict[str, int] = {}
            for cid in order:
                d = model.task_cycles(len(group[cid]) > 1)
                t = max((end[p] + model.lag for p in prereq[cid]), default=0)
                while any(s < t + d and t < e for r in group[cid] for s, e in busy[r]):
                    t += 1
                for r in group[cid]:
                    busy[r].append((t, t + d))
                end[cid] = t + d
            cycles = max(end.values()) + model.lag
            best = cycles if best is None else min(best, cycles)
    assert best is not None
    return best


def _check_feasible(schedule: Schedule, design: Design, team: TeamSettings, model: ActionModel) -> None:
    cap = Capability(design, team)
    prereq = prerequisites_of(design)
    by_id = {t.component_id: t for t in schedule.tasks}
    assert sorted(by_id) == sorted(prereq)
    for t in schedule.tasks:
        group = frozenset(t.coalition)
        assert cap.feasible(t.component_id, group, frozenset(cap.robots))
        start = min(t.starts.values())
        assert t.end == start + model.task_cycles(len(group) > 1)
        for p in prereq[t.component_id]:
            assert start >= by_id[p].end + model.lag
    for robot in cap.robots:
        spans = sorted((min(t.starts.values()), t.end) for t in schedule.tasks if robot in t.coalition)
        assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:], strict=False))
    assert schedule.cycles == max(t.end for t in schedule.tasks) + model.lag


def _random_case(seed: int) -> tuple[Design, TeamSettings]:
    rng = random.Random(seed)
    n = rng.randint(4, 5)
    payloads = rng.choice([[11.0, 11.0], [15.0, 6.0], [9.0, 9.0, 9.0]])
    masses = [rng.choice([2.0, 5.0, 8.0, 14.0]) for _ in range(n)]
    prereq = {i: sorted(rng.sample(range(i), rng.randint(0, min(i, 2)))) for i in range(n)}
    return make_design(masses, prereq), make_team(payloads)


@pytest.mark.parametrize("seed", range(8))
def test_cp_sat_optimum_equals_brute_force_on_small_designs(seed: int) -> None:
    design, team = _random_case(seed)
    model = ActionModel()
    schedule = optimal_schedule(design, team, model, time_limit_s=20)
    assert schedule.optimal and schedule.lower_bound == schedule.cycles
    _check_feasible(schedule, design, team, model)
    assert schedule.cycles == _brute_force_cycles(design, team, model)


def test_longer_motions_and_a_slow_release_change_the_optimum_as_brute_force_says() -> None:
    design = make_design([14.0, 2.0, 2.0, 5.0], {1: [0], 2: [0], 3: [1]})
    team = make_team([9.0, 9.0, 9.0])
    model = ActionModel(ActionDurations(move=2, install=1.5, co_install=2, release=1))
    schedule = optimal_schedule(design, team, model)
    _check_feasible(schedule, design, team, model)
    assert schedule.cycles == _brute_force_cycles(design, team, model)


def test_a_member_no_coalition_can_carry_is_refused_by_name() -> None:
    from appliance.planning.optimal import OptimalError

    with pytest.raises(OptimalError, match="no coalition can install c1"):
        optimal_schedule(make_design([2.0, 40.0]), make_team([11.0, 11.0]))


def test_cli_optimal_prints_json_and_rejects_a_bad_team(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from appliance.cli import main

    path = tmp_path / "components.json"
    save_design(make_design([14.0, 2.0, 3.0], {1: [0], 2: [0]}), path)
    cmd = ["plan", "optimal", "--design", str(path), "--json"]
    assert main([*cmd, "--team", "homogeneous"]) == 0
    doc = json.loads(capsys.readouterr().out)
    # the plate needs both robots (3 cycles), the studs then go in parallel: 3 + 1 + 3 + 1
    assert doc["optimal"] and doc["cycles"] == 8 and doc["tasks"][0]["robots"] == ["cobot_1", "cobot_2"]
    assert main([*cmd, "--team", str(tmp_path / "none.yaml")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "none.yaml" in err


def test_cli_without_ortools_says_so_in_one_line(tmp_path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from appliance.cli import main

    path = tmp_path / "components.json"
    save_design(make_design([2.0]), path)
    monkeypatch.setitem(sys.modules, "ortools.sat.python", None)  # import now fails
    assert main(["plan", "optimal", "--design", str(path)]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "OR-Tools is not installed" in err
