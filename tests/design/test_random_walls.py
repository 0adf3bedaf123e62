"""Randomly laid-out walls drawn in random styles import with every member and role intact."""

from __future__ import annotations

import random

import pytest

from appliance.design.authoring import DrawingStyle
from appliance.design.importer import import_design
from appliance.design.walls import Opening, WallSpec
from tests.design.helpers import draw, footprints_match

KINDS = ["lwpolyline", "lines", "polyline", "block"]


def random_wall(rng: random.Random) -> tuple[WallSpec, DrawingStyle]:
    """A wall with 0-3 windows/doors and a drawing style, both drawn from rng."""
    spacing = rng.choice([16.0, 24.0])
    length = spacing * rng.randint(4, 9)
    openings, x = [], spacing * 1.5
    while x + 40 < length - 20 and rng.random() < 0.7:
        width = rng.choice([24.0, 30.5, 36.0, 48.0])
        bottom = 0.0 if rng.random() < 0.3 else rng.choice([24.0, 36.0])
        openings.append(Opening(x, x + width, bottom, rng.choice([60.875, 72.0, 82.0]),
                                header_depth=rng.choice([5.5, 7.25, 9.25, 11.25]),
                                header_plies=rng.choice([1, 2]), trimmers=rng.choice([1, 2])))
        x += width + 2 * spacing
    gable = not openings and rng.random() < 0.4
    spec = WallSpec(length=length, height=rng.choice([97.125, 109.125]), spacing=spacing,
                    top_plies=1 if gable else rng.choice([1, 2]), openings=openings,
                    peak_height=length * 0.4 + 97 if gable else None)
    style = DrawingStyle(
        units=rng.choice(["inch", "mm", "cm"]), insunits=rng.choice([-1, -1, None]),
        origin=(rng.uniform(-500, 500), rng.uniform(-500, 500)),
        kinds={k: rng.choice(KINDS) for k in ("plate", "stud", "opening", "header", "brace")},
        block_transform=rng.choice(["plain", "rotated", "mirrored", "scaled"]),
        nest=rng.random() < 0.3)
    return spec, style


@pytest.mark.parametrize("seed", range(8))
def test_random_wall_in_random_style_imports_every_member_with_its_role(tmp_path, seed):
    spec, style = random_wall(random.Random(seed))
    design = import_design(draw(tmp_path, spec, style))
    assert footprints_match(design, spec)
    types: dict[str, int] = {}
    for c in design.components:
        types[c.type] = types.get(c.type, 0) + 1
    windows = [o for o in spec.openings if not o.is_door]
    assert types.get("header", 0) == sum(o.header_plies for o in spec.openings)
    assert types.get("king_stud", 0) == 2 * len(spec.openings)
    assert types.get("trimmer", 0) == sum(2 * o.trimmers for o in spec.openings)
    assert types.get("sill_plate", 0) == len(windows)
    assert types.get("bottom_plate", 0) == 1 + sum(1 for o in spec.openings if o.is_door)
