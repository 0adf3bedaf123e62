"""Small designs and teams built in code for planning tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from appliance.design.model import Design, parse_design
from appliance.design.scm import box_geometry
from appliance.planning.settings import RobotSettings, TeamSettings


def make_design(
    masses: Sequence[float],
    prereqs: Mapping[int, Sequence[int]] | None = None,
    boxes: Sequence[Sequence[float]] | None = None,
) -> Design:
    """A design with components c0..cN-1 of the given masses, prerequisites by index."""
    prereqs = prereqs or {}
    comps = []
    for i, mass in enumerate(masses):
        x0, y0, x1, y1 = boxes[i] if boxes else (10.0 * i, 0.0, 10.0 * i + 1.5, 90.0)
        comps.append(
            {
                "component_id": f"c{i}",
                "type": "stud",
                "dxf_entity_id": [f"h{i}"],
                "geometry": box_geometry(x0, y0, x1, y1, orientation_deg=90.0),
                "topology": {"prerequisites": [f"c{j}" for j in prereqs.get(i, ())]},
                "physical": {"mass_kg": mass, "material": "SPF"},
            }
        )
    data = {"frame_id": "test", "wall_name": "test", "components": comps}
    return parse_design(data, "<test>")


def make_team(payloads: Sequence[float], **robot_extra: object) -> TeamSettings:
    """A team cobot_1..cobot_K with the given payloads."""
    robots = [
        RobotSettings(name=f"cobot_{k + 1}", payload_kg=p, **robot_extra)  # type: ignore[arg-type]
        for k, p in enumerate(payloads)
    ]
    return TeamSettings(name="test", robots=robots, zones={"left": [0, 0, 25, 97]})
