"""IFC building models (ifcopenshell) -> 3-D parts -> members.

IfcMember, IfcBeam and IfcColumn elements are the parts; when the model groups them in
IfcElementAssembly wall panels, the panel with the most members is the wall. Each part's
body is tessellated in world coordinates (object placements applied by ifcopenshell) and
measured along its own face directions, so any placement or extrusion direction works.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from appliance.design.audit import Audit
from appliance.design.formats.solid import Part, parts_to_source
from appliance.design.formats.source import Source
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError

PART_CLASSES = ("IfcMember", "IfcBeam", "IfcColumn")
M_TO_IN = 1 / 0.0254


def _open(path: Path) -> Any:
    import ifcopenshell

    try:
        return ifcopenshell.open(str(path))
    except (OSError, RuntimeError, ValueError, SyntaxError) as exc:
        text = " ".join(str(exc).split())[:120] or type(exc).__name__
        raise BadInputError(path, f"not a readable IFC file ({text})") from None
    except Exception as exc:  # ifcopenshell raises its own error types for bad files
        if type(exc).__module__.startswith("ifcopenshell"):
            raise BadInputError(path, f"not a readable IFC file ({type(exc).__name__}: "
                                      f"{' '.join(str(exc).split())[:100]})") from None
        raise


def _assembly_of(el: Any) -> Any | None:
    for rel in getattr(el, "Decomposes", ()) or ():
        if rel.RelatingObject.is_a("IfcElementAssembly"):
            return rel.RelatingObject
    return None


def _box(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(origin corner, 3 edge vectors) of the box around a tessellated part, along its faces."""
    tri = verts[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cross, axis=1)
    ok = area > 1e-12
    normals, area = cross[ok] / area[ok, None], area[ok]
    order = np.argsort(-area)
    a = normals[order[0]]
    b = next((normals[i] for i in order if abs(float(normals[i] @ a)) < 1e-3), None)
    if b is None:
        b = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        b /= np.linalg.norm(b)
    axes = np.array([a, b, np.cross(a, b)])
    proj = verts @ axes.T
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    return lo @ axes, axes * (hi - lo)[:, None]


def read_ifc(path: Path, settings: DesignSettings, audit: Audit) -> Source:
    """The members of the model's wall (IfcMember / IfcBeam / IfcColumn), in inches."""
    import ifcopenshell.geom

    model = _open(path)
    elements = [e for cls in PART_CLASSES for e in model.by_type(cls)]
    if not elements:
        raise BadInputError(path, "no parts: the model has no IfcMember, IfcBeam or IfcColumn")
    panels: dict[int, list[Any]] = {}
    for e in elements:
        asm = _assembly_of(e)
        panels.setdefault(asm.id() if asm is not None else 0, []).append(e)
    name = ""
    if any(k for k in panels):
        key = max((k for k in panels if k), key=lambda k: len(panels[k]))
        asm = model.by_id(key)
        name = asm.Name or ""
        ignored = len(elements) - len(panels[key])
        audit.add("ASSEMBLY", f"wall assembly {asm.Name or asm.GlobalId} ({len(panels[key])} "
                  f"members){f'; {ignored} members of other assemblies or none ignored' if ignored else ''}",
                  [asm.GlobalId])
        elements = panels[key]
    geo = ifcopenshell.geom.settings()
    geo.set("use-world-coords", True)
    parts = []
    for e in elements:
        pid = e.GlobalId
        if e.Representation is None:
            raise BadInputError(path, f"part {pid} ({e.is_a()} {e.Name or ''}): no body geometry")
        try:
            shape: Any = ifcopenshell.geom.create_shape(geo, e)
        except RuntimeError as exc:
            raise BadInputError(path, f"part {pid} ({e.is_a()}): its geometry cannot be built "
                                      f"({' '.join(str(exc).split())[:80]})") from None
        verts = np.array(shape.geometry.verts, dtype=float).reshape(-1, 3) * M_TO_IN
        faces = np.array(shape.geometry.faces, dtype=int).reshape(-1, 3)
        if len(faces) == 0 or not np.all(np.isfinite(verts)):
            raise BadInputError(path, f"part {pid} ({e.is_a()}): empty or invalid geometry")
        origin, axes = _box(verts, faces)
        parts.append(Part(pid, origin, axes))
    project = next(iter(model.by_type("IfcProject")), None)
    name = name or (project.Name if project is not None and project.Name else "") or path.stem
    note = f"IFC {model.schema}: SI metres from ifcopenshell ({len(parts)} parts)"
    return parts_to_source(parts, str(path), name, note, settings, audit)
