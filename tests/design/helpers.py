"""Drawing helpers for design tests: author walls in a style, compare footprints."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from appliance.design.authoring import DrawingStyle, write_drawing
from appliance.design.geometry import same_polygon
from appliance.design.model import Design
from appliance.design.walls import WallSpec, build_wall


def draw(tmp_path: Path, spec: WallSpec, style: DrawingStyle | None = None,
         name: str = "wall.dxf") -> Path:
    """Author the wall as a DXF in the given style and return its path."""
    return write_drawing(build_wall(spec), tmp_path / name, style or DrawingStyle())


def footprint_key(corners) -> tuple:
    """Order-independent, rounded vertex set of a footprint."""
    return tuple(sorted((round(float(x), 2) + 0.0, round(float(y), 2) + 0.0) for x, y in corners))


def expected_footprints(spec: WallSpec) -> list[tuple]:
    """Every component footprint the wall should import to (plies counted once each)."""
    out = []
    for m in build_wall(spec):
        out.extend([footprint_key(m.corners)] * m.plies)
    return sorted(out)


def imported_footprints(design: Design) -> list[tuple]:
    """Footprints of the imported components."""
    return sorted(footprint_key(c.geometry.corners) for c in design.components)


def max_corner_error(a: Design, b: Design) -> float:
    """Largest corner difference between two designs with the same component ids."""
    bb = b.by_id()
    worst = 0.0
    for c in a.components:
        pa = np.array(sorted(map(tuple, c.geometry.corners)))
        pb = np.array(sorted(map(tuple, bb[c.component_id].geometry.corners)))
        worst = max(worst, float(np.abs(pa - pb).max()))
    return worst


def footprints_match(design: Design, spec: WallSpec, tol: float = 0.01) -> bool:
    """Imported footprints equal the drawn ones one-to-one (plies counted), within tol."""
    expected = []
    for m in build_wall(spec):
        expected.extend([np.array(m.corners, dtype=float)] * m.plies)
    got = [np.array(c.geometry.corners, dtype=float) for c in design.components]
    if len(got) != len(expected):
        return False
    used = [False] * len(got)
    for e in expected:
        hit = next((i for i, g in enumerate(got) if not used[i] and same_polygon(g, e, tol)), None)
        if hit is None:
            return False
        used[hit] = True
    return True
