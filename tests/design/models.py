"""Walls as 3-D models written by independent producers: compas_timber (BTLx), ifcopenshell (IFC).

Each member of a WallSpec becomes a box: its elevation footprint, and a z range above the
table (plies of a header stacked 1.5 in each from the table, the rest full depth).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from appliance.design.walls import BRACE_WIDTH, WallSpec, build_wall

IN_MM = 25.4


BRACE_RUN_ON = 3.0  # a brace blank runs this far past the plate faces it is cut against


def braces(spec: WallSpec, depth: float) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """(start, end) of each let-in brace's centreline run past the plates (inches), its
    width across the elevation and its z range: a 1x4 flush with the top face."""
    out = []
    for m in build_wall(spec):
        if m.role != "brace":
            continue
        pts = np.array(m.corners, dtype=float)
        bottom = (pts[0] + pts[1]) / 2
        top = (pts[2] + pts[3]) / 2
        d = (top - bottom) / np.linalg.norm(top - bottom)
        out.append((bottom - d * BRACE_RUN_ON, top + d * BRACE_RUN_ON, depth - 0.75, depth))
    return out


def boxes(spec: WallSpec, depth: float) -> list[tuple[float, float, float, float, float, float]]:
    """(x0, y0, x1, y1, z0, z1) per ply, inches: elevation footprint and z above the table
    (braces are left to :func:`braces`)."""
    out = []
    for m in build_wall(spec):
        if m.role == "brace":
            continue
        pts = np.array(m.corners, dtype=float)
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        for ply in range(m.plies):
            z0, z1 = (ply * 1.5, (ply + 1) * 1.5) if m.label == "HEADER" else (0.0, depth)
            out.append((x0, y0, x1, y1, z0, z1))
    return out


def write_btlx(spec: WallSpec, depth: float, path: Path, lying: bool = False) -> Path:
    """The wall exported by compas_timber's BTLxWriter: standing in the model's XZ plane
    (seen from -Y, x right and z up, the table face at y = depth) or, ``lying``, flat in the
    XY plane on z = 0 as panel lines produce it."""
    from compas.geometry import Point, Vector
    from compas.tolerance import Tolerance
    from compas_timber.elements import Beam
    from compas_timber.fabrication import BTLxWriter
    from compas_timber.model import TimberModel

    def at(x: float, y: float, z: float) -> Point:
        return Point(x * IN_MM, y * IN_MM, z * IN_MM) if lying else \
            Point(x * IN_MM, (depth - z) * IN_MM, y * IN_MM)

    up = Vector(0, 0, 1) if lying else Vector(0, 1, 0)
    model = TimberModel(tolerance=Tolerance(unit="MM"))
    for x0, y0, x1, y1, z0, z1 in boxes(spec, depth):
        zm = (z0 + z1) / 2
        if x1 - x0 >= y1 - y0:
            a, b, width = at(x0, (y0 + y1) / 2, zm), at(x1, (y0 + y1) / 2, zm), y1 - y0
        else:
            a, b, width = at((x0 + x1) / 2, y0, zm), at((x0 + x1) / 2, y1, zm), x1 - x0
        model.add_element(Beam.from_endpoints(a, b, width * IN_MM, (z1 - z0) * IN_MM, z_vector=up))
    for start, end, z0, z1 in braces(spec, depth):
        zm = (z0 + z1) / 2
        model.add_element(Beam.from_endpoints(at(start[0], start[1], zm), at(end[0], end[1], zm),
                                              BRACE_WIDTH * IN_MM, (z1 - z0) * IN_MM, z_vector=up))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path.write_text(BTLxWriter().model_to_xml(model), encoding="utf-8")
    return path


def write_ifc(spec: WallSpec, depth: float, path: Path, origin=(3.0, -2.0, 0.5)) -> Path:
    """The wall as an IfcElementAssembly of IfcMember / IfcBeam / IfcColumn, written with
    ifcopenshell's API: standing along the model's Y axis, seen from +X, at ``origin`` (m)."""
    import ifcopenshell.api
    import ifcopenshell.api.project
    from ifcopenshell.api import run

    f = ifcopenshell.api.project.create_file(version="IFC4")
    project = run("root.create_entity", f, ifc_class="IfcProject", name="Framewright test")
    run("unit.assign_unit", f)  # millimetres
    model = run("context.add_context", f, context_type="Model")
    body = run("context.add_context", f, context_type="Model", context_identifier="Body",
               target_view="MODEL_VIEW", parent=model)
    site = run("root.create_entity", f, ifc_class="IfcSite", name="Site")
    run("aggregate.assign_object", f, products=[site], relating_object=project)
    wall = run("root.create_entity", f, ifc_class="IfcElementAssembly", name="Wall W1")
    run("spatial.assign_container", f, products=[wall], relating_structure=site)
    ox, oy, oz = origin
    members = []
    for x0, y0, x1, y1, z0, z1 in boxes(spec, depth):
        horizontal = x1 - x0 >= y1 - y0
        cls = "IfcBeam" if horizontal else ("IfcColumn" if x1 - x0 > 1.6 else "IfcMember")
        el = run("root.create_entity", f, ifc_class=cls, name=cls[3:])
        length = (x1 - x0 if horizontal else y1 - y0) * 0.0254
        across = (y1 - y0 if horizontal else x1 - x0) * IN_MM
        profile = f.create_entity("IfcRectangleProfileDef", ProfileType="AREA",
                                  XDim=(z1 - z0) * IN_MM, YDim=across)
        rep = run("geometry.add_profile_representation", f, context=body, profile=profile,
                  depth=length)
        run("geometry.assign_representation", f, product=el, representation=rep)
        # model axes: elevation x -> +Y, elevation y -> +Z, z above the table -> +X
        start = np.array([(z0 + z1) / 2, x0 if horizontal else (x0 + x1) / 2,
                          (y0 + y1) / 2 if horizontal else y0]) * 0.0254 + [ox, oy, oz]
        along = np.array([0.0, 1.0, 0.0]) if horizontal else np.array([0.0, 0.0, 1.0])
        xaxis = np.array([1.0, 0.0, 0.0])
        matrix = np.eye(4)
        matrix[:3, 0], matrix[:3, 1], matrix[:3, 2] = xaxis, np.cross(along, xaxis), along
        matrix[:3, 3] = start
        run("geometry.edit_object_placement", f, product=el, matrix=matrix)
        members.append(el)
    for start, end, z0, z1 in braces(spec, depth):
        el = run("root.create_entity", f, ifc_class="IfcMember", name="Brace")
        profile = f.create_entity("IfcRectangleProfileDef", ProfileType="AREA",
                                  XDim=(z1 - z0) * IN_MM, YDim=BRACE_WIDTH * IN_MM)
        rep = run("geometry.add_profile_representation", f, context=body, profile=profile,
                  depth=float(np.linalg.norm(end - start)) * 0.0254)
        run("geometry.assign_representation", f, product=el, representation=rep)
        d = (end - start) / np.linalg.norm(end - start)
        along, xaxis = np.array([0.0, d[0], d[1]]), np.array([1.0, 0.0, 0.0])
        matrix = np.eye(4)
        matrix[:3, 0], matrix[:3, 1], matrix[:3, 2] = xaxis, np.cross(along, xaxis), along
        matrix[:3, 3] = np.array([(z0 + z1) / 2, start[0], start[1]]) * 0.0254 + [ox, oy, oz]
        run("geometry.edit_object_placement", f, product=el, matrix=matrix)
        members.append(el)
    run("aggregate.assign_object", f, products=members, relating_object=wall)
    f.write(str(path))
    return path
