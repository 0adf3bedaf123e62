"""Each robot's own workspace in the planner: reach from its base pose, people per robot."""

from __future__ import annotations

import math

import pytest

from appliance.execution.settings import ExecutionSettings, RobotCell
from appliance.execution.targets import build_targets
from appliance.execution.workspace import Workspace, hull
from appliance.planning.capability import Region, touches
from appliance.planning.planner import Planner
from appliance.planning.settings import load_team
from appliance.workcell import load_workcell
from tests.fixtures.reference_frame import provisional_design

#: leaning in over the south-west corner of the frame, where cobot_1 (south) reaches across
SOUTH_WEST = Region(20.0, -10.0, 40.0, 10.0)


def _planner(**cells: RobotCell) -> tuple[Planner, Workspace]:
    design, team = provisional_design(), load_team("homogeneous")
    targets = build_targets(design, team, ExecutionSettings(robots=cells), load_workcell())
    workspace = Workspace(targets)
    return Planner(design, team, workspace=workspace), workspace


def _build_all(planner: Planner, check) -> set[str]:  # type: ignore[no-untyped-def]
    """Install what each plan assigns until nothing is left to assign; check every plan."""
    installed: set[str] = set()
    for _ in range(60):
        plan = planner.update(installed)
        check(plan)
        if not plan.assignments:
            break
        installed |= set(plan.assignments)
    return installed


def test_a_person_on_one_robots_approach_keeps_only_that_robot_from_the_tasks_there() -> None:
    planner, _ = _planner()
    cap = planner.capability
    blocked = cap.blocked([SOUTH_WEST])
    # stud_1 lies west of the person: cobot_1's arm reaches over them from the south, cobot_2
    # comes from the north; stud_2 lies under the person's arms: nobody may go there.
    assert blocked.robots("stud_1") == {"cobot_1"}
    assert blocked.robots("stud_2") == {"cobot_1", "cobot_2"}
    assert "stud_9" not in blocked  # the east end is nobody's business
    plan = planner.update({"bottom_plate"}, occupancy=[SOUTH_WEST])
    for cid, coalition in plan.assignments.items():
        assert not coalition & blocked.robots(cid), f"{cid} given to a robot a person keeps out"
    assert plan.assignments["stud_1"] == {"cobot_2"}  # the other robot takes it
    assert plan.infeasible["stud_2"] == "person in zone"
    waits = {w["robot"]: w for w in plan.to_json()["waiting"]}
    assert waits["cobot_1"]["region"] == [20.0, -10.0, 40.0, 10.0]
    assert {"stud_1", "stud_2"} <= set(waits["cobot_1"]["components"])
    assert "stud_1" not in waits["cobot_2"]["components"]
    assert waits["cobot_1"]["idle"] is False  # it works elsewhere meanwhile
    after = planner.update({"bottom_plate"})  # the person left
    assert "stud_2" in after.assignments and after.waiting == ()


def test_a_task_under_way_finishes_when_a_person_comes_near_only_the_next_ones_wait() -> None:
    planner, _ = _planner()
    before = planner.update({"bottom_plate"})
    mine = before.tasks_of("cobot_1")[0]
    at_south_stock = Region(110.0, -45.0, 130.0, -30.0)  # keeps cobot_1 from all its work
    plan = planner.update({"bottom_plate"}, occupancy=[at_south_stock],
                          working={"cobot_1": (mine, 2.0)})
    assert plan.tasks_of("cobot_1") == [mine], "it finishes what it holds, and takes nothing new"
    waits = [w for w in plan.to_json()["waiting"] if w["robot"] == "cobot_1"]
    assert waits and all(mine not in w["components"] for w in waits)
    assert plan.waiting == planner.update({"bottom_plate"}, occupancy=[at_south_stock],
                                          working={"cobot_1": (mine, 1.0)}).waiting
    idle = planner.update({"bottom_plate", mine}, occupancy=[at_south_stock])
    assert not idle.tasks_of("cobot_1") and idle.tasks_of("cobot_2")  # done: now it waits


def test_a_person_at_one_robots_stock_keeps_it_from_all_its_work_but_not_the_other() -> None:
    planner, _ = _planner()
    at_south_stock = Region(110.0, -45.0, 130.0, -30.0)
    plan = planner.update({"bottom_plate"}, occupancy=[at_south_stock])
    assert plan.assignments and all(co == {"cobot_2"} for co in plan.assignments.values())
    waits = {w["robot"]: w for w in plan.to_json()["waiting"]}
    assert set(waits) == {"cobot_1"} and waits["cobot_1"]["idle"] is True
    assert set(waits["cobot_1"]["components"]) == set(plan.frontier)


def test_the_planner_never_gives_a_robot_a_task_out_of_its_own_reach() -> None:
    # both calibrated onto the south edge, 3.7 m apart, 3.5 m reach: each end is one robot's
    south = [0.0, 0.0, math.pi / 2]
    planner, workspace = _planner(cobot_1=RobotCell(base=[1.2, -0.7, 0.0, *south], reach_m=3.5),
                                  cobot_2=RobotCell(base=[4.9, -0.7, 0.0, *south], reach_m=3.5))
    targets = workspace.targets
    given: dict[str, frozenset[str]] = {}

    def check(plan) -> None:  # type: ignore[no-untyped-def]
        for cid, coalition in plan.assignments.items():
            poses = targets.for_task(cid, sorted(coalition))
            assert all(p.reachable for p in poses.values()), (cid, coalition)
        given.update(plan.assignments)

    assert _build_all(planner, check) == set(planner.capability.eligible)  # the whole frame
    assert given["stud_1"] == {"cobot_1"} and given["stud_9"] == {"cobot_2"}
    assert not targets.for_task("stud_9", ["cobot_1"])["cobot_1"].reachable


def test_reach_comes_from_each_robots_base_pose_not_the_teams_station() -> None:
    # cobot_1 calibrated to the west end (its team station says x = 60 in): studs there are its own
    west = RobotCell(base=[0.3, -0.6, 0.0, 0.0, 0.0, 1.2], reach_m=1.9)
    planner, _ = _planner(cobot_1=west, cobot_2=RobotCell(reach_m=0.5))
    cap = planner.capability
    assert "cobot_1" in cap.eligible["stud_1"] and "cobot_1" not in cap.eligible["stud_9"]
    assert cap.eligible["stud_9"] == ()
    assert cap.why_infeasible("stud_9", frozenset(planner.robots), frozenset()) == (
        "out of reach of every available robot")


@pytest.mark.parametrize("box, hit", [((0, 0, 1, 1), True), ((3, 3, 4, 4), False),
                                      ((2.6, 2.6, 3, 3), False), ((-5, 0.5, 5, 0.6), True)])
def test_a_box_touches_a_convex_region_only_where_they_overlap(box, hit) -> None:  # type: ignore[no-untyped-def]
    triangle = hull([(0.0, 0.0), (4.0, 0.0), (0.0, 4.0), (1.0, 1.0)])
    assert len(triangle) == 3
    assert touches(triangle, Region(*box)) is hit
