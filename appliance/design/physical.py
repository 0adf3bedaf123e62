"""Physical properties: z ranges above the table, mass from dimensions and density."""

from __future__ import annotations

import re

from appliance.design.geometry import polygon_area
from appliance.design.members import Member
from appliance.design.naming import Named
from appliance.design.settings import LUMBER_DEPTHS, DesignSettings

INCH3_TO_M3 = 1.6387064e-5
_LUMBER = re.compile(r"\b(2)\s*[xX\u00d7]\s*(3|4|6|8)\b")


def wall_lumber(texts: list[str], default: str) -> str:
    """The wall lumber named most often in the drawing's notes (e.g. '2x6'), else default."""
    counts: dict[str, int] = {}
    for text in texts:
        for a, b in _LUMBER.findall(text):
            key = f"{a}x{b}"
            counts[key] = counts.get(key, 0) + 1
    if not counts:
        return default
    return max(counts.items(), key=lambda kv: (kv[1], kv[0] == default))[0]


def z_range(c: Named, depth: float, settings: DesignSettings) -> tuple[float, float]:
    """Flat on the table: full depth; header plies stacked; braces flush with the top."""
    if c.type == "header":
        t = settings.ply_thickness_in
        return (c.ply * t, (c.ply + 1) * t)
    if c.type == "diagonal_brace":
        return (depth - settings.brace_thickness_in, depth)
    return (0.0, depth)


def mass_kg(m: Member, z: tuple[float, float], density: float) -> float:
    """Footprint area x thickness x density."""
    return polygon_area(m.corners) * (z[1] - z[0]) * INCH3_TO_M3 * density


def constants(lumber: str, settings: DesignSettings) -> dict:
    """The construction constants recorded in the SCM root."""
    return {
        "lumber": lumber,
        "lumber_thickness_in": 1.5,
        "wall_depth_in": LUMBER_DEPTHS[lumber],
        "material": settings.material,
        "density_kg_m3": settings.density_kg_m3,
        "brace_lumber": "1x4",
        "brace_thickness_in": settings.brace_thickness_in,
        "header_ply_thickness_in": settings.ply_thickness_in,
        "inch3_to_m3": INCH3_TO_M3,
    }
