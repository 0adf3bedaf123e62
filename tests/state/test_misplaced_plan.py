"""A misplaced member: not installed, not built on, and not handed to a robot to install."""

from __future__ import annotations

from appliance.planning.frontier import Frontier
from appliance.planning.planner import Planner
from appliance.planning.settings import load_team
from tests.fixtures.reference_frame import STUDS, provisional_design

DESIGN = provisional_design()


def test_held_member_leaves_the_frontier_and_returns_when_set_right():
    f = Frontier.from_design(DESIGN)
    f.update({"bottom_plate"})
    assert "stud_3" in f.snapshot()
    delta = f.update({"bottom_plate"}, held={"stud_3"})
    assert "stud_3" not in f.snapshot() and delta.removed == {"stud_3"}
    delta = f.update({"bottom_plate"})
    assert "stud_3" in f.snapshot() and delta.added == {"stud_3"}


def test_planner_assigns_no_robot_to_a_misplaced_member_nor_builds_on_it():
    planner = Planner(DESIGN, load_team("homogeneous"))
    done = {"bottom_plate", *STUDS, "window_1_king_stud_left", "window_1_king_stud_right"}
    plan = planner.update(done - {"stud_3"}, held={"stud_3"})
    assert "stud_3" not in plan.assignments and "stud_3" not in plan.frontier
    assert "top_plate_layer_1" not in plan.frontier  # needs stud_3, which is not in place
    plan = planner.update(done - {"stud_3"})  # the crew set it right... or took it away
    assert "stud_3" in plan.assignments
