"""DXF -> segments -> member rectangles -> typed components -> component array A (SCM).

`import_design(path)` is the one entry point (docs/interfaces.md); every problem with the
drawing is a one-line :class:`BadInputError` naming the file.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from appliance.design import checks, physical, scm
from appliance.design.classify import classify, orientation
from appliance.design.members import Member, pair_members
from appliance.design.model import Design, parse_design
from appliance.design.naming import name_components
from appliance.design.reader import Drawing, read_drawing
from appliance.design.segments import merge_lines
from appliance.design.settings import DesignSettings
from appliance.design.topology import check_acyclic, connected, derive_rules
from appliance.design.units import decide_scale
from appliance.errors import BadInputError

log = logging.getLogger(__name__)


def import_design(path: str | Path, settings: DesignSettings | None = None) -> Design:
    """Read a wall elevation DXF and return its component array as a validated SCM Design."""
    settings = settings or DesignSettings()
    path = Path(path)
    drawing = read_drawing(path)
    src = str(path)
    members, note = reconstruct(drawing, settings)
    return build_design(drawing, members, note, settings, frame_name(drawing, path), src)


def reconstruct(drawing: Drawing, settings: DesignSettings) -> tuple[list[Member], str]:
    """Members of the frame (inches, design frame) and the units decision."""
    src = drawing.source
    if not drawing.starts:
        if drawing.texts:
            raise BadInputError(src, f"the drawing has only annotation ({len(drawing.texts)} "
                                     "texts) and no line geometry in model space")
        if drawing.skipped:
            kinds = ", ".join(sorted(drawing.skipped))
            raise BadInputError(src, f"no lines or polylines in model space (only {kinds})")
        raise BadInputError(src, "the drawing is empty (no entities in model space)")
    starts, ends = np.array(drawing.starts), np.array(drawing.ends)
    pts = np.concatenate([starts, ends])
    extent = float(np.max(pts.max(axis=0) - pts.min(axis=0))) or 1.0
    raw_lines = merge_lines(starts, ends, drawing.handles, 1e-6 * extent)
    decision = decide_scale(raw_lines, drawing.insunits, settings.lumber_dims_in,
                            settings.tolerance_in, src)
    if decision is None:
        raise BadInputError(src, f"no framing member found: {len(starts)} line segments form no "
                                 "pair of parallel edges a lumber thickness apart")
    s = decision.inches_per_unit
    lines = merge_lines(starts * s, ends * s, drawing.handles, settings.merge_tolerance_in,
                        drawing.layers)
    members = pair_members(lines, settings.lumber_dims_in, settings.tolerance_in)
    if not members:
        raise BadInputError(src, f"no framing member found: {len(starts)} line segments form no "
                                 "closed lumber-sized rectangle")
    members = checks.largest_cluster(members, settings.tolerance_in)
    checks.open_polylines(drawing, lines, s, members, settings)
    checks.assign_plies(drawing, s, members, settings.tolerance_in, settings.lumber_dims_in)
    checks.line_plies(members, lines)
    checks.text_plies(members, drawing, s)
    checks.no_overlaps(members, src, settings.tolerance_in)
    origin = np.concatenate([m.corners for m in members]).min(axis=0)
    for m in members:
        m.corners = m.corners - origin
    log.info("%s: %d members (%s)", src, len(members), decision.note)
    return members, decision.note


def frame_name(drawing: Drawing, path: Path) -> str:
    """The title: the tallest text that is not a lumber note, else the file name."""
    texts = [(h, -i, t.strip()) for i, (t, h) in enumerate(drawing.texts)
             if t.strip() and not physical.wall_lumber([t], "") and len(t.strip()) <= 80]
    return max(texts)[2] if texts else path.stem


def build_design(drawing: Drawing, members: list[Member], note: str, settings: DesignSettings,
                 name: str, src: str) -> Design:
    """Type, name, z, mass, topology and rules -> the SCM Design."""
    tol = settings.tolerance_in
    roles = classify(members, tol)
    named = name_components(members, roles)
    if not roles.bottom_plates:
        raise BadInputError(src, "no bottom plate: the frame has no horizontal member at its base")
    lumber = physical.wall_lumber([t for t, _ in drawing.texts], settings.lumber)
    depth = physical.constants(lumber, settings)["wall_depth_in"]
    z = {n.component_id: physical.z_range(n, depth, settings) for n in named}
    links = connected(named, members, z, tol)
    rules = derive_rules(named, members, links, tol)
    prereq = {cid: sorted({r for rule in rs for r in rule["requires"]}) for cid, rs in rules.items()}
    check_acyclic(prereq, src)
    rect_no = {n.component_id: i for i, n in enumerate(named)}
    groups: dict[str | None, list[str]] = {}
    for n in named:
        if n.group_id:
            groups.setdefault(n.group_id, []).append(n.component_id)
    comps = []
    for n in named:
        m = members[n.member]
        mass = physical.mass_kg(m, z[n.component_id], settings.density_kg_m3)
        comps.append(scm.component(n, m, z[n.component_id], mass, settings.material, rect_no,
                                   groups, links[n.component_id], rules[n.component_id]))
    unexpected = [k for k in range(len(members)) if not roles.types[k]]
    if unexpected:
        log.warning("%s: %d members could not be typed", src, len(unexpected))
    constants = physical.constants(lumber, settings)
    constants["units_decision"] = note
    constants["angled_members"] = sum(1 for m in members if orientation(m) == "a")
    data = {
        "frame_id": name,
        "wall_name": name,
        "units": "inch",
        "source_file": Path(src).name,
        "construction_constants": constants,
        "components": comps,
    }
    return parse_design(data, src)
