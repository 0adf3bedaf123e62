"""Members beside openings read right in every lumber depth: 2x4, 2x6, 2x8 and metric.

In a 2x4 wall a two-ply header's top (3.0 in) lies half an inch below the king studs and
trimmers beside it (3.5 in); a tolerance taken as half the gap between the two levels (a
quarter inch, well inside the depth noise) read those installed members as "table or lower
surface". Each wall here has a door, a window, blocking and a brace: every member type.
"""

from __future__ import annotations

import numpy as np
import pytest

from appliance.agents.base import AgentChain
from appliance.agents.geometric import GeometricBackend
from appliance.design.authoring import DrawingStyle, write_drawing
from appliance.design.importer import import_design
from appliance.design.walls import Brace, Opening, WallSpec, build_wall
from appliance.perception.pipeline import perceive
from appliance.sim.buildorder import random_build_order
from appliance.sim.render import render_frame
from appliance.sim.scene import PlacementSpec, SceneSpec
from appliance.state.synthesis import synthesize

WALL = WallSpec(length=192, height=97.125, spacing=16, blocking_y=48.0,
                braces=[Brace(x_bottom=150.0, x_top=186.0)],
                openings=[Opening(22, 60, 0, 82.0, header_depth=9.25),
                          Opening(96, 132, 36, 72, header_depth=7.25)])
TYPES = {"bottom_plate", "top_plate", "stud", "king_stud", "trimmer", "header", "sill_plate",
         "cripple", "blocking", "diagonal_brace"}


@pytest.fixture(scope="module")
def drawing(tmp_path_factory):
    return write_drawing(build_wall(WALL), tmp_path_factory.mktemp("wall") / "wall.dxf",
                         DrawingStyle())


def _wrong(design, installed: list[str], seed: int) -> list[str]:
    scene = SceneSpec(seed=seed, reported_pose="true", placement=PlacementSpec(crew=True, slip_share=0.0))
    frame = render_frame(design, installed, scene)
    state = synthesize(design, frame, perceive(frame, design), AgentChain([GeometricBackend()]))
    return [f"{c.component_id}: {c.status} ({c.reason[:90]})" for c in state.components
            if (c.status == "installed") != (c.component_id in installed)]


@pytest.mark.parametrize("lumber", ["2x4", "2x6", "2x8", "38x89", "45x145"])
def test_every_member_of_a_door_and_window_wall_reads_right_in_this_lumber(drawing, lumber):
    design = import_design(drawing, lumber=lumber)
    assert {c.type for c in design.components} == TYPES
    depth = {round(c.geometry.z_range[1], 2) for c in design.components if c.type == "king_stud"}
    assert len(depth) == 1 and abs(depth.pop() - {"2x4": 3.5, "2x6": 5.5, "2x8": 7.25,
                                                  "38x89": 3.5, "45x145": 5.71}[lumber]) < 0.05
    order = random_build_order(design, np.random.default_rng(7))
    complete = _wrong(design, order, 21)
    partial = _wrong(design, order[: len(order) // 2], 22)
    assert not complete and not partial, (complete, partial)


def test_a_2x4_door_walls_kings_and_trimmer_are_installed_the_rest_of_the_opening_not(drawing):
    design = import_design(drawing, lumber="2x4")
    by = design.by_id()
    opening = sorted(c for c in by if c.startswith("door_1_"))
    shown = ["bottom_plate_1", "bottom_plate_2", "door_1_king_stud_left",
             "door_1_king_stud_right", "door_1_trimmer_left_1"]
    assert set(shown) <= set(by) and len(opening) > 5
    assert not _wrong(design, shown, 3)
