"""Minimal-change update (eq. 2, 3): exact against brute force, balanced, explained."""

from __future__ import annotations

from itertools import chain, combinations, product

from hypothesis import given, settings
from hypothesis import strategies as st

from appliance.planning.capability import Capability, Region
from appliance.planning.planner import Plan, Planner, edit_distance, workload_deviation
from appliance.planning.settings import load_team
from appliance.state.events import DetectEvent
from tests.fixtures.reference_frame import provisional_design
from tests.planning.builders import make_design, make_team

HUMAN = DetectEvent(human_installs=frozenset({"x"}))


def _all_coalitions(robots: list[str]) -> list[frozenset[str]]:
    return [frozenset(c) for c in chain.from_iterable(combinations(robots, k) for k in range(1, len(robots) + 1))]


def _brute_force_min_distance(cap: Capability, plan: Plan, prev: Plan, available: frozenset[str], blocked: frozenset[str]) -> int:
    """The smallest eq.-3 distance over every feasible plan for the same frontier."""
    robots = sorted(available)
    tasks = sorted(plan.frontier)
    options = []
    for cid in tasks:
        ok = [] if cid in blocked else [c for c in _all_coalitions(robots) if cap.feasible(cid, c, available)]
        options.append(ok or [frozenset()])
    best = None
    for choice in product(*options):
        cand = Plan(plan.t, {c: co for c, co in zip(tasks, choice, strict=True) if co}, {}, plan.frontier)
        d = edit_distance(cand, prev)
        best = d if best is None else min(best, d)
    assert best is not None
    return best


@st.composite
def replanning_cases(draw):  # type: ignore[no-untyped-def]
    n = draw(st.integers(1, 6))
    masses = draw(st.lists(st.floats(0.5, 25.0), min_size=n, max_size=n))
    prereq = {i: sorted(draw(st.sets(st.integers(0, max(i - 1, 0)), max_size=2)) - {i}) for i in range(n)}
    prereq = {i: [j for j in p if j < i] for i, p in prereq.items()}
    payloads = draw(st.lists(st.floats(3.0, 15.0), min_size=1, max_size=3))
    ids = [f"c{i}" for i in range(n)]
    first = draw(st.sets(st.sampled_from(ids)))
    second = draw(st.sets(st.sampled_from(ids)))
    down = draw(st.sets(st.sampled_from([f"cobot_{k + 1}" for k in range(len(payloads))]), max_size=1))
    person = draw(st.booleans())
    return masses, prereq, payloads, first, second, down, person


@settings(max_examples=200, deadline=None)
@given(replanning_cases())
def test_minimal_change_update_equals_brute_force_minimum(case) -> None:  # type: ignore[no-untyped-def]
    masses, prereq, payloads, first, second, down, person = case
    design = make_design(masses, prereq)
    planner = Planner(design, make_team(payloads))
    prev = planner.update(first)
    occupancy = ["left"] if person else []
    plan = planner.update(second, HUMAN, occupancy=occupancy, unavailable=down)
    cap = planner.capability
    available = frozenset(planner.robots) - frozenset(down)
    blocked = cap.blocked(cap.zone_regions(occupancy))
    assert plan.edit_distance == edit_distance(plan, prev)
    assert plan.edit_distance == _brute_force_min_distance(cap, plan, prev, available, blocked)
    for cid in plan.frontier:
        if cid in plan.assignments:
            assert cid not in blocked and cap.feasible(cid, plan.assignments[cid], available)
        else:
            assert plan.infeasible[cid]
            assert cid in blocked or not any(cap.feasible(cid, c, available) for c in _all_coalitions(sorted(available)))


def test_no_event_and_no_change_keeps_the_same_plan_object() -> None:
    planner = Planner(provisional_design(), load_team("homogeneous"))
    plan = planner.update(set())
    assert planner.update(set(), None) is plan


def test_bottom_plate_needs_both_eleven_kg_robots_and_studs_need_one() -> None:
    planner = Planner(provisional_design(), load_team("homogeneous"))
    assert planner.update(set()).assignments["bottom_plate"] == {"cobot_1", "cobot_2"}
    plan = planner.update({"bottom_plate"})
    assert all(len(plan.assignments[c]) == 1 for c in plan.frontier)


def test_new_tasks_are_balanced_across_robots() -> None:
    planner = Planner(provisional_design(), load_team("scalable"))
    plan = planner.update({"bottom_plate"})
    load = plan.workload(planner.robots)
    assert max(load.values()) - min(load.values()) <= 1
    assert workload_deviation(plan, planner.robots) < 0.5


def test_heterogeneous_team_gives_plates_to_the_fifteen_kg_robot_alone() -> None:
    planner = Planner(provisional_design(), load_team("heterogeneous"))
    assert planner.update(set()).assignments["bottom_plate"] == {"cobot_1"}


def test_human_install_of_a_planned_task_leaves_other_assignments_untouched() -> None:
    planner = Planner(provisional_design(), load_team("homogeneous"))
    planner.update(set())
    before = planner.update({"bottom_plate"})
    taken = "stud_5"
    plan = planner.update({"bottom_plate", taken}, DetectEvent(human_installs=frozenset({taken})))
    assert plan.edit_distance == 0
    for cid, coalition in before.assignments.items():
        if cid != taken:
            assert plan.assignments[cid] == coalition


def test_full_replanning_changes_assignments_that_minimal_change_keeps() -> None:
    design = provisional_design()
    distances = {}
    for method in ("minimal_change", "full_replanning"):
        planner = Planner(design, load_team("homogeneous"), method=method)
        planner.update(set())
        planner.update({"bottom_plate"})
        plan = planner.update({"bottom_plate", "stud_1"}, DetectEvent(human_installs=frozenset({"stud_1"})))
        distances[method] = plan.edit_distance
    assert distances["minimal_change"] == 0
    assert distances["full_replanning"] > 0


def test_every_infeasible_task_says_why() -> None:
    design = make_design([30.0, 2.0, 2.0], boxes=[(0, 0, 10, 10), (200, 0, 210, 10), (100, 0, 110, 10)])
    team = make_team([11.0, 11.0], station_in=[0.0, 0.0], reach_in=50.0)
    planner = Planner(design, team)
    plan = planner.update(set(), occupancy=[Region(95, 0, 96, 5)])
    assert plan.infeasible["c0"].startswith("no robot strong enough")
    assert plan.infeasible["c1"] == "out of reach of every available robot"
    assert plan.infeasible["c2"] == "person in zone"
    assert not plan.assignments


def test_person_leaving_the_zone_makes_the_task_feasible_again() -> None:
    planner = Planner(make_design([2.0]), make_team([11.0]))
    assert planner.update(set(), occupancy=["left"]).infeasible == {"c0": "person in zone"}
    assert planner.update(set()).assignments == {"c0": frozenset({"cobot_1"})}


def test_failed_robot_tasks_move_to_the_robots_still_in_service() -> None:
    planner = Planner(make_design([2.0, 2.0]), make_team([11.0, 11.0]))
    planner.update(set())
    plan = planner.update(set(), DetectEvent(unexplained=frozenset({"c0"})), unavailable=["cobot_1"])
    assert set(plan.assignments.values()) == {frozenset({"cobot_2"})}


@settings(max_examples=150, deadline=None)
@given(replanning_cases())
def test_new_tasks_get_a_smallest_coalition_and_no_robot_is_left_idle_while_one_waits(case) -> None:  # type: ignore[no-untyped-def]
    masses, prereq, payloads, first, second, down, person = case
    planner = Planner(make_design(masses, prereq), make_team(payloads))
    prev = planner.update(first)
    plan = planner.update(second, HUMAN, unavailable=down)
    available = frozenset(planner.robots) - frozenset(down)
    cap = planner.capability
    fresh = [c for c in plan.assignments if not (c in prev.frontier and prev.assignments.get(c) == plan.assignments[c])]
    for cid in fresh:
        assert plan.assignments[cid] in cap.smallest_coalitions(cid, available)
    load = plan.workload(planner.robots)
    idle = [r for r in available if load[r] == 0]
    # equal task lengths: no robot gets a second task that a robot with none could do alone
    for cid in fresh:
        (robot,) = plan.assignments[cid] if len(plan.assignments[cid]) == 1 else (None,)
        if robot is not None and load[robot] >= 2:
            assert not [r for r in idle if frozenset({r}) in cap.smallest_coalitions(cid, available)]


def test_a_new_task_goes_to_the_robot_that_will_be_free_first() -> None:
    planner = Planner(make_design([2.0, 2.0, 2.0, 2.0], {2: [0], 3: [1]}), make_team([11.0, 11.0]))
    first = planner.update(set())
    assert {first.assignments["c0"], first.assignments["c1"]} == {frozenset({"cobot_1"}), frozenset({"cobot_2"})}
    holder = next(iter(first.assignments["c1"]))
    other = next(iter(first.assignments["c0"]))
    working = {holder: ("c1", 3.0), other: ("c0", 1.0)}
    plan = planner.update({"c0"}, working=working)  # c0 done: c2 admissible
    assert plan.assignments["c2"] == {other} and plan.assignments["c1"] == first.assignments["c1"]
    plan = planner.update({"c0", "c2"}, working={holder: ("c1", 1.0)})
    assert plan.edit_distance == 0 and plan.assignments["c1"] == first.assignments["c1"]


def test_the_strong_robot_is_kept_for_what_only_it_can_lift_on_equal_starts() -> None:
    planner = Planner(make_design([14.0, 2.0]), make_team([15.0, 6.0]))
    plan = planner.update(set())
    assert plan.assignments == {"c0": {"cobot_1"}, "c1": {"cobot_2"}}


def test_full_replanning_re_solves_from_scratch_on_every_change_without_memory() -> None:
    design = make_design([2.0] * 6)  # six independent studs, two equal robots
    kept = 0
    for seed in range(60):
        planner = Planner(design, make_team([11.0, 11.0]), method="full_replanning", seed=seed)
        before = planner.update(set())
        plan = planner.update({"c0"})  # a robot finished c0: no human event, still re-solved
        assert not plan.replanned
        kept += sum(plan.assignments[c] == before.assignments[c] for c in plan.assignments)
    # no hidden stickiness: each remaining task keeps its robot about half of the time
    assert 0.35 < kept / (60 * 5) < 0.65
    minimal = Planner(design, make_team([11.0, 11.0]))
    before = minimal.update(set())
    assert all(minimal.update({"c0"}).assignments[c] == before.assignments[c] for c in before.frontier - {"c0"})


def test_plan_lets_robots_turn_to_urgent_work_only_where_the_chain_bounds_the_rest() -> None:
    design = provisional_design()
    after_plate = {"bottom_plate"}
    # three 9 kg robots: 84 robot-cycles left over 3 robots is less than the 31-cycle chain ahead
    assert Planner(design, load_team("scalable")).update(after_plate).preempt
    # two robots: the work per robot (42 cycles) bounds the rest, dropped travel would be lost
    assert not Planner(design, load_team("homogeneous")).update(after_plate).preempt
    chain = make_design([2.0] * 4, {1: [0], 2: [1], 3: [2]})  # one chain: always chain-bound
    assert Planner(chain, make_team([11.0, 11.0])).update(set()).preempt
    spread = make_design([2.0] * 8)  # eight independent studs, one robot: work-bound
    assert not Planner(spread, make_team([11.0])).update(set()).preempt
