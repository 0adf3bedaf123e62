"""Physical properties: z ranges above the table, mass from dimensions and density."""

from __future__ import annotations

from appliance.design.geometry import polygon_area
from appliance.design.lumber import Lumber, parse_size
from appliance.design.members import Member
from appliance.design.naming import Named
from appliance.design.settings import DesignSettings

INCH3_TO_M3 = 1.6387064e-5


def z_range(c: Named, m: Member, settings: DesignSettings) -> tuple[float, float]:
    """Flat on the table: the member's depth; plies stacked; braces flush with the top.

    A 3-D model's own z ranges stand unless the command line or the site resized the wall.
    """
    if m.z_plies is not None and m.lumber_source in {"model", "plies"}:
        return m.z_plies[min(c.ply, len(m.z_plies) - 1)]
    depth = m.depth_in if m.depth_in is not None else parse_size(settings.lumber).depth_in
    if c.type == "header" or m.plies > 1:
        t = settings.ply_thickness_in
        return (c.ply * t, (c.ply + 1) * t)
    if c.type == "diagonal_brace":
        return (depth - settings.brace_thickness_in, depth)
    return (0.0, depth)


def mass_kg(m: Member, z: tuple[float, float], density: float) -> float:
    """Footprint area x thickness x density."""
    return polygon_area(m.corners) * (z[1] - z[0]) * INCH3_TO_M3 * density


def constants(lumber: Lumber, source: str, settings: DesignSettings) -> dict:
    """The construction constants recorded in the SCM root."""
    return {
        "lumber": lumber.name,
        "lumber_source": source,
        "lumber_thickness_in": lumber.thickness_in,
        "wall_depth_in": lumber.depth_in,
        "material": settings.material,
        "density_kg_m3": settings.density_kg_m3,
        "brace_lumber": "1x4",
        "brace_thickness_in": settings.brace_thickness_in,
        "header_ply_thickness_in": settings.ply_thickness_in,
        "inch3_to_m3": INCH3_TO_M3,
    }
