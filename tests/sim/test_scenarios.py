"""The planning experiment (Table II/IV): runs end, bounds hold, edit distance behaves as the paper says."""

from __future__ import annotations

import json
import random
import subprocess
import sys

import pytest

from appliance.design.model import save_design
from appliance.execution.settings import ActionDurations
from appliance.planning.actions import ActionModel
from appliance.planning.frontier import prerequisites_of
from appliance.planning.settings import load_team
from appliance.sim.humans import AdversarialPolicy, HumanSettings, World, make_policy
from appliance.sim.scenarios import SCENARIOS, SimulationSettings, cycles_lower_bound, run_scenario
from appliance.sim.taskloop import run_episode
from tests.fixtures.reference_frame import provisional_design

DESIGN = provisional_design()


@pytest.mark.parametrize("sid", sorted(SCENARIOS))
def test_every_scenario_completes_above_its_lower_bound(sid: str) -> None:
    row, results = run_scenario(DESIGN, sid, runs=3, seed=1)
    assert row.completed == 1.0
    if SCENARIOS[sid].policy in ("no_intervention", "adversarial"):  # people who install beat it
        assert all(r.cycles >= row.lower_bound_cycles for r in results)
    assert row.workload_deviation.mean >= 0.0
    assert row.time_ms.mean > 0.0


@pytest.mark.parametrize("sid", ["S2", "S3", "S4", "S5", "S7"])
def test_minimal_change_has_zero_edit_distance_under_interventions(sid: str) -> None:
    row, results = run_scenario(DESIGN, sid, runs=4, seed=2)
    assert sum(len(r.edit_distances) for r in results) > 0  # there were replanning iterations
    assert row.edit_distance.mean == 0.0


def test_full_replanning_changes_assignments_under_the_adversary() -> None:
    row, results = run_scenario(DESIGN, "S6", runs=4, seed=2)
    assert row.edit_distance.mean > 0.0


def test_no_intervention_run_takes_the_same_cycles_every_time() -> None:
    row, _ = run_scenario(DESIGN, "S1", runs=3, seed=5)
    assert row.cycles.std == 0.0 and row.interventions.mean == 0


def test_cooperative_people_shorten_the_assembly() -> None:
    s1, _ = run_scenario(DESIGN, "S1", runs=3, seed=3)
    s7, _ = run_scenario(DESIGN, "S7", runs=3, seed=3)
    assert s7.cycles.mean < s1.cycles.mean


def test_lower_bound_is_work_over_capacity_for_the_reference_frame() -> None:
    # 24 single tasks x 3 cycles + 3 plates x 3 cycles x 2 robots = 90 robot-cycles / 2 robots.
    assert cycles_lower_bound(DESIGN, load_team("homogeneous"), ActionDurations()) == 46


def test_action_durations_from_configuration_stretch_the_run() -> None:
    team = load_team("homogeneous")
    policy = make_policy("no_intervention", HumanSettings(), random.Random(0))
    slow = ActionDurations(move=2, pick=1, install=2, co_pick=1, co_install=2)
    fast_run = run_episode(DESIGN, team, policy)
    slow_run = run_episode(DESIGN, team, policy, durations=slow)
    assert slow_run.cycles > fast_run.cycles >= cycles_lower_bound(DESIGN, team, ActionDurations())
    assert slow_run.cycles >= cycles_lower_bound(DESIGN, team, slow)


def test_robot_failures_are_retried_and_keep_the_edit_distance_zero() -> None:
    settings = SimulationSettings(failure_rate=0.1)
    row, results = run_scenario(DESIGN, "S1", runs=3, seed=4, settings=settings)
    assert row.completed == 1.0
    assert sum(r.robot_failures for r in results) > 0
    assert row.edit_distance.mean == 0.0


def test_adversary_removes_a_support_of_planned_or_admissible_work() -> None:
    world = World(prerequisites_of(DESIGN))
    world.installed = {"bottom_plate", "window_1_king_stud_left", "stud_1"}
    policy = AdversarialPolicy(HumanSettings(rate=1.0, start_after=0), random.Random(0))
    trimmer = "window_1_trimmer_left_1"
    act = policy.act(5, world, {trimmer: frozenset({"cobot_1"})}, busy=[trimmer])
    # stud_1 supports nothing admissible yet; the plate carries installed members
    assert act is not None and (act.kind, act.component_id) == ("remove", "window_1_king_stud_left")


def test_cli_simulate_prints_json_rows_and_rejects_a_missing_design(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "components.json"
    save_design(DESIGN, path)
    cmd = [sys.executable, "-m", "appliance.cli", "plan", "simulate", "--scenario", "S6",
           "--runs", "2", "--seed", "0", "--json", "--no-optimal", "--design", str(path)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    doc = json.loads(out.stdout)
    assert doc["rows"][0]["scenario"] == "S6" and doc["rows"][0]["runs"] == 2
    bad = subprocess.run(cmd[:-1] + [str(tmp_path / "missing.json")], capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and len(bad.stderr.splitlines()) == 1


def test_recorded_trace_has_one_column_per_cycle_and_draws() -> None:
    from appliance.design.model import TYPE_COLORS
    from appliance.execution.show import render_trace

    team = load_team("homogeneous")
    policy = make_policy("adversarial", HumanSettings(rate=0.5, budget=3), random.Random(1))
    run = run_episode(DESIGN, team, policy, record=True)
    assert len(run.trace) == run.cycles and run.trace[0] == {"cobot_1": "bottom_plate", "cobot_2": "bottom_plate"}
    img = render_trace(run.trace, {c.component_id: c.type for c in DESIGN.components}, TYPE_COLORS, run.replan_cycles)
    assert img.shape[1] > run.cycles * 12 and img.shape[2] == 3


def test_default_random_people_speed_the_build_up() -> None:
    s1, _ = run_scenario(DESIGN, "S1", runs=1, seed=0)
    s2, results = run_scenario(DESIGN, "S2", runs=10, seed=0)
    kinds = [i.kind for r in results for i in r.interventions]
    assert kinds.count("install") > kinds.count("remove") > 0
    assert s2.cycles.mean < s1.cycles.mean


def test_random_people_never_install_a_member_a_robot_is_working_on() -> None:
    world = World(prerequisites_of(DESIGN))
    world.installed = {"bottom_plate"}
    policy = make_policy("random", HumanSettings(rate=1.0, start_after=0, install_share=1.0), random.Random(0))
    admissible = world.admissible()
    busy = admissible[:-1]
    acts = [policy.act(t, world, {}, busy) for t in range(5)]
    assert {a.component_id for a in acts if a is not None} == {admissible[-1]}


def test_policy_parameters_are_stated_in_one_line_each() -> None:
    people = SimulationSettings().humans
    line = people["random"].describe("random")
    assert "rate 0.3/cycle" in line and "90% installs" in line and "at most 12 actions" in line
    heavy = HumanSettings(max_mass_kg=5.0, types=["stud"])
    assert "up to 5 kg of type stud" in heavy.describe("cooperative")
    assert heavy.handles(4.0, "stud") and not heavy.handles(6.0, "stud") and not heavy.handles(1.0, "cripple")


def test_minimal_change_never_moves_work_in_motion_and_full_replanning_pays_for_it() -> None:
    s5, _ = run_scenario(DESIGN, "S5", runs=4, seed=2)
    s6, results = run_scenario(DESIGN, "S6", runs=4, seed=2)
    assert s5.reassigned_in_motion.mean == 0.0
    assert s6.reassigned_in_motion.mean > 0.0
    costs = [c for r in results for c in r.lost("reassigned")]
    worst = ActionModel().task_cycles(True) * 2 + ActionModel().recovery_cycles(True) * 2
    assert all(0 < c <= worst for c in costs)


def test_cli_human_mix_changes_the_random_policy_and_is_checked(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from appliance.cli import main

    path = tmp_path / "components.json"
    save_design(DESIGN, path)
    cmd = ["plan", "simulate", "--scenario", "S2", "--runs", "1", "--no-optimal", "--design", str(path)]
    assert main([*cmd, "--human-mix", "1.5"]) == 2
    capsys.readouterr()
    assert main([*cmd, "--human-mix", "0.25"]) == 0
    out = capsys.readouterr().out
    assert "25% installs" in out and "action model:" in out


@pytest.mark.parametrize("team", ["homogeneous", "heterogeneous", "scalable"])
def test_no_intervention_run_ends_within_ten_percent_of_the_exact_optimum(team: str) -> None:
    pytest.importorskip("ortools")
    from appliance.planning.optimal import optimal_schedule

    best = optimal_schedule(DESIGN, load_team(team), time_limit_s=30)
    run = run_episode(DESIGN, load_team(team), make_policy("no_intervention", HumanSettings(), random.Random(0)))
    assert best.optimal and best.cycles <= run.cycles <= 1.10 * best.cycles
