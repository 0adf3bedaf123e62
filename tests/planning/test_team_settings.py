"""Team presets and capability profiles from configuration."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from appliance.errors import BadInputError, ConfigError
from appliance.planning.capability import Capability
from appliance.planning.settings import RobotSettings, TeamSettings, load_team
from tests.fixtures.reference_frame import provisional_design


def test_paper_teams_load_from_their_presets() -> None:
    payloads = {name: [r.payload_kg for r in load_team(name).robots]
                for name in ("homogeneous", "heterogeneous", "scalable")}
    assert payloads == {"homogeneous": [11.0, 11.0], "heterogeneous": [15.0, 6.0], "scalable": [9.0, 9.0, 9.0]}


def test_unknown_preset_and_bad_yaml_are_one_line_errors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(BadInputError):
        load_team("octopus")
    bad = tmp_path / "team.yaml"
    bad.write_text("name: t\nrobots:\n  - {name: a, payload_kg: 11, reach: 3}\n")
    with pytest.raises(ConfigError, match="line 3"):
        load_team(bad)


def test_reach_needs_a_station_and_tools_need_known_types() -> None:
    with pytest.raises(ValidationError):
        RobotSettings(name="a", payload_kg=5, reach_in=40)
    with pytest.raises(ValidationError):
        RobotSettings(name="a", payload_kg=5, end_effector={"handles": ["window"]})


def test_reach_limits_which_robots_can_serve_a_member() -> None:
    team = TeamSettings(robots=[
        RobotSettings(name="west", payload_kg=11, station_in=[0, -20], reach_in=80),
        RobotSettings(name="east", payload_kg=11, station_in=[240, -20], reach_in=80),
    ])
    cap = Capability(provisional_design(), team)
    everyone = frozenset({"west", "east"})
    assert cap.smallest_coalitions("stud_1", everyone) == (frozenset({"west"}),)
    assert cap.smallest_coalitions("stud_9", everyone) == (frozenset({"east"}),)
    assert cap.smallest_coalitions("bottom_plate", everyone) == (frozenset({"west", "east"}),)
    assert cap.smallest_coalitions("window_1_sill_plate", everyone) == ()


def test_end_effector_limits_member_types() -> None:
    team = TeamSettings(robots=[
        RobotSettings(name="vac", payload_kg=20, end_effector={"name": "vacuum", "handles": ["stud"]}),
    ])
    cap = Capability(provisional_design(), team)
    assert cap.smallest_coalitions("stud_1", frozenset({"vac"})) == (frozenset({"vac"}),)
    assert cap.why_infeasible("bottom_plate", frozenset({"vac"}), frozenset()) == "no end-effector handles bottom_plate"
