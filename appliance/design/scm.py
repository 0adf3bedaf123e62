"""Component array A -> SCM dictionaries (components.json, contracts.md + interfaces.md)."""

from __future__ import annotations

import math

import numpy as np

from appliance.design.members import Member
from appliance.design.naming import Named


def _r(v: float) -> float:
    return round(float(v), 4) + 0.0


def geometry(m: Member, z: tuple[float, float]) -> dict:
    """A^geo: bounding box, corners, z range, length, width, orientation, centre."""
    c = m.corners
    start = min(range(len(c)), key=lambda k: (round(float(c[k][1]), 6), round(float(c[k][0]), 6)))
    c = np.roll(c, -start, axis=0)  # counter-clockwise from the lowest, leftmost corner
    ang = m.angle
    if ang >= 180.0 - 1e-6:
        ang = 0.0
    return {
        "bounding_box": [_r(c[:, 0].min()), _r(c[:, 1].min()), _r(c[:, 0].max()), _r(c[:, 1].max())],
        "corners": [[_r(x), _r(y)] for x, y in c],
        "z_range": [_r(z[0]), _r(z[1])],
        "length": _r(m.length),
        "width": _r(m.width),
        "orientation_deg": _r(ang),
        "center": [_r(c[:, 0].mean()), _r(c[:, 1].mean())],
    }


def box_geometry(x0: float, y0: float, x1: float, y1: float,
                 z_range: tuple[float, float] = (0, 5.5),
                 orientation_deg: float | None = None) -> dict:
    """A^geo of an axis-aligned box, unrounded (designs built in code).

    ``orientation_deg`` defaults to 0 for a box longer in x, else 90.
    """
    if orientation_deg is None:
        orientation_deg = 0.0 if x1 - x0 > y1 - y0 else 90.0
    return {
        "bounding_box": [x0, y0, x1, y1],
        "corners": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
        "z_range": list(z_range),
        "length": max(x1 - x0, y1 - y0),
        "width": min(x1 - x0, y1 - y0),
        "orientation_deg": orientation_deg,
        "center": [(x0 + x1) / 2, (y0 + y1) / 2],
    }


def label_for(n: Named, rect_no: dict[str, int], groups: dict[str | None, list[str]]) -> str:
    """Design-image label: the rect number, or 'a/b' over a layer group's rects."""
    if n.group_id is None:
        return str(rect_no[n.component_id])
    return "/".join(str(rect_no[c]) for c in groups[n.group_id])


def component(n: Named, m: Member, z: tuple[float, float], mass: float, material: str,
              rect_no: dict[str, int], groups: dict[str | None, list[str]],
              connected: list[str], dk: list[dict]) -> dict:
    """One SCM component with the seven sub-arrays of A."""
    prereq = sorted({r for rule in dk for r in rule["requires"]})
    handles = sorted(m.handles)
    if m.plies > 1 and len(m.ply_handles) == m.plies:
        handles = sorted(m.ply_handles[n.ply])
    return {
        "component_id": n.component_id,
        "type": n.type,
        "dxf_entity_id": handles,
        "design_rectangle_id": f"rect_{rect_no[n.component_id]:03d}",
        "label": label_for(n, rect_no, groups),
        "opening": n.opening,
        "geometry": geometry(m, z),
        "layer": {"group_id": n.group_id, "index": n.index},
        "topology": {"connected_to": sorted(connected), "prerequisites": prereq},
        "physical": {"mass_kg": round(mass, 4), "material": material},
        "dk": dk,
    }


def direction_deg(m: Member) -> float:
    """Orientation of the long axis in degrees, for logging."""
    return math.degrees(math.atan2(float(m.d[1]), float(m.d[0]))) % 180.0


def bbox_all(members: list[Member]) -> np.ndarray:
    """[xmin, ymin, xmax, ymax] over all members."""
    pts = np.concatenate([m.corners for m in members])
    return np.r_[pts.min(axis=0), pts.max(axis=0)]
