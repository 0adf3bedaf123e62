"""Built-up members: coincident outlines (one layer or several) and ply labels.

A built-up member (a 2-ply header, a doubled plate) is drawn as one outline per ply on
top of each other, on one layer or on several, or as one outline labelled "(2) 2x10",
"DBL", "2-PLY". Geometry alone cannot tell a ply from an accidental duplicate, so plies
are accepted only on horizontal members (headers, plates, sills, beams); two coincident
verticals or braces are refused naming both handles.
"""

from __future__ import annotations

import re

import numpy as np

from appliance.design.audit import Audit
from appliance.design.classify import orientation
from appliance.design.geometry import overlaps, polygon_area, same_polygon
from appliance.design.members import Member
from appliance.design.reader import Drawing
from appliance.design.segments import Line
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError

_PLY_LABEL = re.compile(r"\(\s*(\d)\s*\)|\b(\d)\s*-?\s*PLY\b|\b(DBL|DOUBLE|TRIPLE|TPL|TRPL)\b"
                        r"|\b(\d)\s*-\s*(?=\d{1,3}(?:\.\d)?\s*[xX\u00d7])", re.IGNORECASE)
_WORDS = {"DBL": 2, "DOUBLE": 2, "TRIPLE": 3, "TPL": 3, "TRPL": 3}
KIND = {"v": "vertical member (a stud)", "a": "angled member (a brace)"}


def label_plies(text: str) -> int | None:
    """The ply count a label states ('(2) 2x10' -> 2, '3-ply' -> 3, 'DBL' -> 2), else None."""
    hit = _PLY_LABEL.search(text)
    if not hit:
        return None
    n = int(hit.group(1) or hit.group(2) or hit.group(4) or _WORDS[hit.group(3).upper()])
    return n if 1 <= n <= 4 else None


def _boxes(members: list[Member]) -> np.ndarray:
    return np.array([[*m.corners.min(axis=0), *m.corners.max(axis=0)] for m in members])


def _align(ref: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """pts reordered so that row k is the corner nearest ref[k]."""
    d = np.linalg.norm(ref[:, None, :] - pts[None, :, :], axis=2)
    return pts[d.argmin(axis=1)]


def merge_coincident(members: list[Member], ply_tol: float, audit: Audit) -> list[Member]:
    """Member candidates a little apart (drafting tolerance) become one, at their mean."""
    if not members:
        return members
    centers = np.array([m.corners.mean(axis=0) for m in members])
    used = [False] * len(members)
    out = []
    for i, m in enumerate(members):
        if used[i]:
            continue
        near = np.nonzero(np.hypot(*(centers - centers[i]).T) <= 2 * ply_tol)[0]
        group = [j for j in near if not used[j] and len(members[j].corners) == len(m.corners)
                 and same_polygon(m.corners, members[j].corners, ply_tol)]
        for j in group:
            used[j] = True
        if len(group) > 1:
            stack = np.array([_align(m.corners, members[j].corners) for j in group])
            spread = float(np.abs(stack - stack.mean(axis=0)).max())
            m.corners = stack.mean(axis=0)
            m.width = float(np.mean([members[j].width for j in group]))
            m.span = (float(np.mean([members[j].span[0] for j in group])),
                      float(np.mean([members[j].span[1] for j in group])))
            for j in group:
                m.handles |= members[j].handles
            if spread > 1e-6:
                c = m.corners.mean(axis=0)
                audit.add("NEAR_COINCIDENT", f"outlines up to {2 * spread:.3f} in apart near "
                          f"({c[0]:.2f}, {c[1]:.2f}) merged into one member at their mean",
                          sorted(m.handles))
        out.append(m)
    return out


def _reshape(m: Member, corners: np.ndarray) -> None:
    """Give a member new corners (the mean of its near-coincident outlines)."""
    m.corners = corners
    along = corners @ m.d
    m.span = (float(along.min()), float(along.max()))
    n = np.array([-m.d[1], m.d[0]])
    across = corners @ n
    m.width = float(across.max() - across.min())


def _lumber_like(pts: np.ndarray, dims: tuple[float, ...], tol: float) -> bool:
    """A quadrilateral whose width across its longest edge is a lumber dimension."""
    edges = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    width = polygon_area(pts) / max(float(edges.max()), 1e-9)
    return bool(np.min(np.abs(np.array(dims) - width)) <= 5 * tol)


def refuse_stacked(m: Member, handles: list[str], source: str) -> None:
    """Coincident outlines of a member that cannot be built up are a drafting error."""
    kind = orientation(m)
    if kind == "h":
        return
    c = m.corners.mean(axis=0)
    raise BadInputError(source, (
        f"duplicate outlines: handles {handles[0]} and {handles[1]} draw the same "
        f"{KIND[kind]} twice near ({c[0]:.2f}, {c[1]:.2f}) in; only horizontal members "
        "(headers, plates, sills, beams) are built up in plies"))


def outline_plies(drawing: Drawing, scale: float, members: list[Member],
                  settings: DesignSettings, audit: Audit) -> None:
    """Coincident closed outlines, on one layer or on several, are the plies of one member."""
    if not drawing.outlines:
        return
    tol = settings.tolerance_in
    match_tol = max(2 * tol, settings.ply_tolerance_in + tol)
    box = _boxes(members)
    x0, y0 = box[:, :2].min(axis=0)
    x1, y1 = box[:, 2:].max(axis=0)
    max_area = max(float(np.prod(b[2:] - b[:2])) for b in box)
    centers = np.array([m.corners.mean(axis=0) for m in members])
    matched: dict[int, list] = {}
    for outline in drawing.outlines:
        pts = outline.points * scale
        c = pts.mean(axis=0)
        near = np.nonzero(np.hypot(*(centers - c).T) < 1.0)[0]
        hit = next((k for k in near if same_polygon(members[k].corners, pts, match_tol)), None)
        if hit is not None:
            matched.setdefault(int(hit), []).append(outline)
            continue
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        inside = lo[0] >= x0 - tol and lo[1] >= y0 - tol and hi[0] <= x1 + tol and hi[1] <= y1 + tol
        if (inside and len(pts) == 4 and float(np.prod(hi - lo)) <= 2 * max_area
                and _lumber_like(pts, settings.lumber_dims_in, tol)
                and (any(overlaps(members[k].corners, pts, 2 * tol) for k in range(len(members)))
                     or any(o is not outline and len(o.points) == 4
                            and overlaps(o.points * scale, pts, 2 * tol) for o in drawing.outlines))):
            raise BadInputError(drawing.source, (
                f"outline (handle {outline.handle}, layer {outline.layer}) overlaps other members "
                f"and forms no member near ({c[0]:.2f}, {c[1]:.2f}) in (duplicate or misdrawn)"))
    for k, outs in matched.items():
        if len(outs) < 2:
            continue
        m = members[k]
        handles = [o.handle for o in outs]
        refuse_stacked(m, handles, drawing.source)
        stack = np.array([_align(m.corners, o.points * scale) for o in outs])
        if len(stack[0]) == len(m.corners) and float(np.abs(stack - stack[0]).max()) > 1e-6:
            _reshape(m, stack.mean(axis=0))
        m.plies = len(outs)
        m.ply_layers = [o.layer for o in outs]
        m.ply_handles = [{o.handle} for o in outs]
        layers = sorted(set(m.ply_layers))
        where = f"layer {layers[0]}" if len(layers) == 1 else f"layers {', '.join(layers)}"
        c = m.corners.mean(axis=0)
        audit.add("PLY_OUTLINES", f"{m.plies} coincident outlines on {where} near "
                  f"({c[0]:.2f}, {c[1]:.2f}): {m.plies} plies stacked in z in drawing order",
                  handles)


def _copies(line: Line, lo: float, hi: float) -> dict[str, tuple[int, list[str]]]:
    """Per layer: how many times [lo, hi] is drawn on this line, and the handles drawing it."""
    total: dict[str, float] = {}
    handles: dict[str, list[str]] = {}
    for p0, p1, h, layer in line.pieces:
        over = min(p1, hi) - max(p0, lo)
        if over > 0:
            total[layer] = total.get(layer, 0.0) + over
            handles.setdefault(layer, []).append(h)
    span = max(hi - lo, 1e-9)
    return {k: (int(np.floor(v / span + 0.25)), handles[k]) for k, v in total.items()}


def line_plies(members: list[Member], lines: list[Line], audit: Audit) -> None:
    """LINE-drawn headers and beams whose both long sides are drawn again (on the same layer
    or on others) are built up in plies. Thin members are left alone: their sides are also
    their neighbours' sides (trimmers, king studs, plate layers), so a copy cannot be told."""
    for m in members:
        if m.plies > 1 or m.low < 0 or orientation(m) != "h" or m.width <= 1.5 + 1e-6:
            continue
        lo, hi = m.span
        a, b = _copies(lines[m.low], lo, hi), _copies(lines[m.high], lo, hi)
        per_layer = {k: min(a[k][0], b[k][0]) for k in a if k in b and min(a[k][0], b[k][0]) > 0}
        n = sum(per_layer.values())
        if n <= 1:
            continue
        layers = sorted(per_layer)
        m.plies = n
        m.ply_layers = [k for k in layers for _ in range(per_layer[k])]
        m.ply_handles = [{h for side in (a, b) for h in side[k][1]} for k in m.ply_layers]
        where = f"layer {layers[0]}" if len(layers) == 1 else f"layers {', '.join(layers)}"
        audit.add("PLY_LAYERS", f"member at y={m.corners[:, 1].min():.3f} drawn {n} times in "
                  f"lines on {where}: {n} plies", sorted(m.handles))


def _band_stack(members: list[Member], k: int, tol: float = 0.05) -> int:
    """How many thin horizontals lie side by side with member k over its whole length (a
    doubled top plate drawn as two bands: its "DBL" label agrees with the drawing)."""
    def box(i: int) -> np.ndarray:
        return np.r_[members[i].corners.min(axis=0), members[i].corners.max(axis=0)]

    band = {k}
    grew = True
    while grew:
        grew = False
        for j, m in enumerate(members):
            if j in band or orientation(m) != "h":
                continue
            b = box(j)
            for i in list(band):
                a = box(i)
                if (abs(a[0] - b[0]) <= 1.0 and abs(a[2] - b[2]) <= 1.0
                        and (abs(a[3] - b[1]) <= tol or abs(b[3] - a[1]) <= tol)):
                    band.add(j)
                    grew = True
                    break
    return len(band)


def apply_labels(members: list[Member], labels: dict[int, list[str]], audit: Audit) -> None:
    """Cross-check ply labels with the outlines; a single wide horizontal takes its label."""
    for k, texts in labels.items():
        m = members[k]
        for text in texts:
            n = label_plies(text)
            if n is None:
                continue
            c = m.corners.mean(axis=0)
            where = f"near ({c[0]:.2f}, {c[1]:.2f})"
            if m.plies > 1 and n != m.plies:
                audit.add("PLY_LABEL_CONFLICT", f"label {text.strip()!r} {where} says {n} plies but "
                          f"{m.plies} outlines are drawn: {m.plies} plies kept", sorted(m.handles))
            elif m.plies == 1 and n > 1:
                if orientation(m) == "h" and m.width > 1.5 + 1e-6:
                    m.plies = n
                    m.ply_handles = [set(m.handles) for _ in range(n)]
                    audit.add("PLY_LABEL", f"single outline {where} labelled {text.strip()!r}: "
                              f"{n} plies", sorted(m.handles))
                elif _band_stack(members, k) != n:
                    audit.add("PLY_LABEL_CONFLICT", f"label {text.strip()!r} {where} says {n} plies "
                              "but one outline of a member that shows its thickness is drawn: "
                              "1 ply kept", sorted(m.handles))
            break
