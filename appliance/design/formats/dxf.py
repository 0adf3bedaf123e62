"""DXF elevation drawings -> members: segments, rebuilt rectangles, plies, orientation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from appliance.design import checks, labels, lumber, plies
from appliance.design.audit import Audit
from appliance.design.formats.source import Source
from appliance.design.members import Member, pair_members
from appliance.design.orient import normalise
from appliance.design.reader import IGNORED_LAYER, Drawing, read_drawing
from appliance.design.segments import Line, merge_lines
from appliance.design.settings import DesignSettings
from appliance.design.units import decide_scale
from appliance.errors import BadInputError


def read_dxf(path: Path, settings: DesignSettings, audit: Audit) -> Source:
    """Read the drawing, rebuild its members in the design frame; labels and notes."""
    drawing = read_drawing(path)
    members, lines, scale, note = _members(drawing, settings)
    mirrored = _wall_mirrored(drawing)
    lin, what, flipped = normalise(members, mirrored is not None)
    if what:
        _transform(drawing, lin)
        members, lines, scale, note = _members(drawing, settings)
        audit.add("MIRRORED" if flipped else "ROTATED", what)
    elif mirrored is not None:
        audit.add("MIRRORED", f"the wall is one block reference (handle {mirrored}) inserted "
                  "mirrored: imported as it appears on the sheet", [mirrored])
    audit.add("UNITS", note)
    _ignored(drawing, audit)
    n_found = len(members)
    members = plies.merge_coincident(members, settings.ply_tolerance_in, audit)
    members = checks.largest_cluster(members, settings.tolerance_in)
    if len(members) < n_found:
        audit.add("DETACHED", f"{n_found - len(members)} rectangle(s) not touching the frame "
                  "ignored (title block, details)")
    _refuse_arcs(drawing, scale, members, settings)
    checks.open_polylines(drawing, lines, scale, members, settings)
    plies.outline_plies(drawing, scale, members, settings, audit)
    plies.line_plies(members, lines, audit)
    attached, notes = labels.attach(members, drawing, scale)
    plies.apply_labels(members, attached, audit)
    checks.no_overlaps(members, drawing.source, settings.tolerance_in)
    origin = np.concatenate([m.corners for m in members]).min(axis=0)
    for m in members:
        m.corners = m.corners - origin
    return Source(str(path), frame_name(drawing, path), members, attached, notes, note)


def _members(drawing: Drawing, settings: DesignSettings
             ) -> tuple[list[Member], list[Line], float, str]:
    """Every lumber rectangle of the drawing (inches), its lines, the scale and the units."""
    src = drawing.source
    if not drawing.starts:
        if drawing.texts:
            raise BadInputError(src, f"the drawing has only annotation ({len(drawing.texts)} "
                                     "texts) and no line geometry in model space")
        if drawing.skipped or drawing.arcs or drawing.ignored_layers:
            kinds = ", ".join(sorted({*drawing.skipped, *(["arc polylines"] if drawing.arcs else []),
                                      *(f"layer {k}" for k in drawing.ignored_layers)}))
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
    members = pair_members(lines, settings.lumber_dims_in, settings.tolerance_in,
                           settings.ply_tolerance_in)
    if not members:
        raise BadInputError(src, f"no framing member found: {len(starts)} line segments form no "
                                 "closed lumber-sized rectangle")
    return members, lines, s, decision.note


def _wall_mirrored(drawing: Drawing) -> str | None:
    """The handle of the one mirroring block reference the whole wall is drawn in, if any."""
    if not drawing.mirrored or drawing.length <= 0:
        return None
    handle, length = max(drawing.mirrored.items(), key=lambda kv: kv[1])
    return handle if length >= 0.6 * drawing.length else None


def _transform(drawing: Drawing, lin: np.ndarray) -> None:
    """Apply a 2x2 linear map to every coordinate of the drawing, in place."""
    def apply(pts):
        return [tuple(map(float, p)) for p in (np.asarray(pts, dtype=float) @ lin.T)] if pts else pts

    drawing.starts = apply(drawing.starts)
    drawing.ends = apply(drawing.ends)
    drawing.text_points = apply(drawing.text_points)
    for outline in (*drawing.outlines, *drawing.arcs):
        outline.points = outline.points @ lin.T
    for open_line in drawing.open_polylines:
        open_line.points = open_line.points @ lin.T


def _ignored(drawing: Drawing, audit: Audit) -> None:
    for layer, count in sorted(drawing.ignored_layers.items()):
        why = ("a layer for sheathing, finishes or hidden lines" if IGNORED_LAYER.search(layer)
               else "a hidden/dashed linetype")
        audit.add("IGNORED_LAYER", f"{count} entities on layer {layer} ignored ({why})")


def _refuse_arcs(drawing: Drawing, scale: float, members: list[Member],
                 settings: DesignSettings) -> None:
    """A polyline with arc segments where a member is drawn cannot be a member outline."""
    if not drawing.arcs:
        return
    pts_all = np.concatenate([m.corners for m in members])
    (x0, y0), (x1, y1) = pts_all.min(axis=0), pts_all.max(axis=0)
    for arc in drawing.arcs:
        pts = arc.points * scale
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        size = np.sort(hi - lo)
        inside = lo[0] >= x0 - 1 and lo[1] >= y0 - 1 and hi[0] <= x1 + 1 and hi[1] <= y1 + 1
        lumber_wide = np.min(np.abs(np.array(settings.lumber_dims_in) - size[0])) <= 0.25
        if inside and lumber_wide and size[1] > 3 * size[0]:
            raise BadInputError(drawing.source, (
                f"polyline with arc segments (handle {arc.handle}, layer {arc.layer}) is drawn "
                "where a member is: member outlines must have straight edges (explode the arcs "
                "or redraw the member)"))


def frame_name(drawing: Drawing, path: Path) -> str:
    """The title: the tallest text that is not a lumber note, else the file name."""
    texts = [(h, -i, t.strip()) for i, (t, h) in enumerate(drawing.texts)
             if t.strip() and not lumber.mentions(t) and len(t.strip()) <= 80]
    return max(texts)[2] if texts else path.stem
