"""Consistency checks on reconstructed members: the frame cluster, plies and bad drawings."""

from __future__ import annotations

import logging
import re

import numpy as np

from appliance.design.classify import orientation
from appliance.design.geometry import overlaps, polygon_area, same_polygon, touches
from appliance.design.members import Member
from appliance.design.reader import Drawing
from appliance.design.segments import Line
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError

log = logging.getLogger(__name__)


def _boxes(members: list[Member]) -> np.ndarray:
    return np.array([[*m.corners.min(axis=0), *m.corners.max(axis=0)] for m in members])


def _near_pairs(boxes: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """Index pairs whose bounding boxes touch (within tol)."""
    ok = ((boxes[:, None, 0] <= boxes[None, :, 2] + tol) & (boxes[None, :, 0] <= boxes[:, None, 2] + tol)
          & (boxes[:, None, 1] <= boxes[None, :, 3] + tol) & (boxes[None, :, 1] <= boxes[:, None, 3] + tol))
    i, j = np.nonzero(np.triu(ok, 1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def largest_cluster(members: list[Member], tol: float) -> list[Member]:
    """Keep the largest group of touching members: the frame (title blocks etc. drop out)."""
    parent = list(range(len(members)))

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for i, j in _near_pairs(_boxes(members), tol):
        if find(i) != find(j) and touches(members[i].corners, members[j].corners, tol):
            parent[find(i)] = find(j)
    clusters: dict[int, list[int]] = {}
    for k in range(len(members)):
        clusters.setdefault(find(k), []).append(k)
    best = max(clusters.values(), key=len)
    if len(clusters) > 1:
        log.info("kept the frame (%d members); ignored %d detached rectangle(s)",
                 len(best), len(members) - len(best))
    return [members[k] for k in sorted(best)]


def _covered(p: np.ndarray, q: np.ndarray, lines: list[Line], tol: float) -> bool:
    v = q - p
    length = float(np.hypot(*v))
    if length < tol:
        return True
    d = v / length
    for ln in lines:
        if abs(abs(float(d @ ln.d)) - 1) > 1e-4:
            continue
        if abs(float(p @ ln.n) - ln.offset) > tol or abs(float(q @ ln.n) - ln.offset) > tol:
            continue
        a, b = sorted((float(p @ ln.d), float(q @ ln.d)))
        if ln.u0 <= a + tol and ln.u1 >= b - tol:
            return True
    return False


def open_polylines(drawing: Drawing, lines: list[Line], scale: float, members: list[Member],
                   settings: DesignSettings) -> None:
    """A three-sided open polyline whose gap nothing closes is a member drawn unclosed."""
    if not drawing.open_polylines:
        return
    box = _boxes(members)
    x0, y0 = box[:, :2].min(axis=0)
    x1, y1 = box[:, 2:].max(axis=0)
    tol = settings.tolerance_in
    for op in drawing.open_polylines:
        pts = op.points * scale
        if len(pts) != 4:
            continue
        gap = float(np.hypot(*(pts[0] - pts[-1])))
        edges = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
        if edges.min() > 1.5 * max(settings.lumber_dims_in) + tol:
            continue  # closing it would not make a lumber-sized quadrilateral
        inside = (pts[:, 0].min() >= x0 - tol and pts[:, 0].max() <= x1 + tol
                  and pts[:, 1].min() >= y0 - tol and pts[:, 1].max() <= y1 + tol)
        if inside and not _covered(pts[-1], pts[0], lines, tol):
            raise BadInputError(drawing.source, (
                f"open polyline (handle {op.handle}, layer {op.layer}) does not close: a member "
                f"outline has a gap of {gap:.3g} in between its first and last vertex"))


def _lumber_like(pts: np.ndarray, dims: tuple[float, ...], tol: float) -> bool:
    """A quadrilateral whose width across its longest edge is a lumber dimension."""
    edges = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    width = polygon_area(pts) / max(float(edges.max()), 1e-9)
    return bool(np.min(np.abs(np.array(dims) - width)) <= 5 * tol)


def assign_plies(drawing: Drawing, scale: float, members: list[Member], tol: float,
                 dims: tuple[float, ...] = (1.5, 3.5, 5.5, 7.25, 9.25, 11.25)) -> None:
    """Coincident closed outlines on different layers are plies; on one layer, duplicates."""
    if not drawing.outlines:
        return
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
        hit = next((k for k in near if same_polygon(members[k].corners, pts, 2 * tol)), None)
        if hit is not None:
            matched.setdefault(int(hit), []).append(outline)
            continue
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        inside = lo[0] >= x0 - tol and lo[1] >= y0 - tol and hi[0] <= x1 + tol and hi[1] <= y1 + tol
        if (inside and len(pts) == 4 and float(np.prod(hi - lo)) <= 2 * max_area
                and _lumber_like(pts, dims, tol)
                and (any(overlaps(members[k].corners, pts, 2 * tol) for k in range(len(members)))
                     or any(o is not outline and len(o.points) == 4
                            and overlaps(o.points * scale, pts, 2 * tol) for o in drawing.outlines))):
            raise BadInputError(drawing.source, (
                f"outline (handle {outline.handle}, layer {outline.layer}) overlaps other members "
                f"and forms no member near ({c[0]:.2f}, {c[1]:.2f}) in (duplicate or misdrawn)"))
    for k, outs in matched.items():
        layers = [o.layer for o in outs]
        for i, layer in enumerate(layers):
            if layer in layers[:i]:
                first = outs[layers.index(layer)]
                raise BadInputError(drawing.source, (
                    f"overlapping duplicate outlines: handles {first.handle} and {outs[i].handle} "
                    f"on layer {layer} draw the same member twice"))
        if len(outs) > 1:
            if orientation(members[k]) != "h":
                raise BadInputError(drawing.source, (
                    f"overlapping duplicate outlines: handles {outs[0].handle} and {outs[1].handle} "
                    "draw the same non-horizontal member twice (only headers are built up in plies)"))
            members[k].plies = len(outs)
            members[k].ply_layers = layers
            members[k].ply_handles = [{o.handle} for o in outs]


def line_plies(members: list[Member], lines: list[Line]) -> None:
    """LINE-drawn built-up members: both long sides drawn again on another layer are plies."""
    for m in members:
        if m.plies > 1 or orientation(m) != "h" or m.width <= 1.5 + 1e-6:
            continue
        lo, hi = m.span
        need = 0.95 * (hi - lo)
        a = lines[m.low].layer_coverage(lo, hi)
        b = lines[m.high].layer_coverage(lo, hi)
        layers = sorted(k for k in a if a[k] >= need and b.get(k, 0.0) >= need)
        if len(layers) > 1:
            m.plies = len(layers)
            m.ply_layers = layers
            m.ply_handles = [{h for ln in (lines[m.low], lines[m.high]) for p0, p1, h, lay in ln.pieces
                              if lay == layer and min(p1, hi) - max(p0, lo) > 0} for layer in layers]
            log.info("member at y=%.3f drawn on %d layers: %d plies", m.corners[:, 1].min(),
                     len(layers), len(layers))


_PLY_NOTE = re.compile(r"\((\d)\)|\b(\d)\s*-?\s*PLY\b|\b(DOUBLE|TRIPLE)\b", re.IGNORECASE)


def text_plies(members: list[Member], drawing: Drawing, scale: float) -> None:
    """A single header outline labelled '(2) 2x10', '2-PLY' or 'DOUBLE' is built up in plies."""
    for m in members:
        if m.plies > 1 or orientation(m) != "h" or m.width <= 1.5 + 1e-6:
            continue
        (x0, y0), (x1, y1) = m.corners.min(axis=0) - 2.0, m.corners.max(axis=0) + 2.0
        for (text, _), (px, py) in zip(drawing.texts, drawing.text_points, strict=True):
            if not (x0 <= px * scale <= x1 and y0 <= py * scale <= y1):
                continue
            hit = _PLY_NOTE.search(text)
            if hit:
                word = (hit.group(3) or "").upper()
                n = int(hit.group(1) or hit.group(2) or (2 if word == "DOUBLE" else 3))
                if 1 < n <= 4:
                    m.plies = n
                    m.ply_handles = [set(m.handles) for _ in range(n)]
                    log.info("header at y=%.3f labelled %r: %d plies", y0 + 2.0, text, n)
                    break


def no_overlaps(members: list[Member], source: str, tol: float) -> None:
    """Square-cut members may touch but never share area (braces are let in, so exempt)."""
    boxes = _boxes(members)
    for i, j in _near_pairs(boxes, -tol):
        a, b = members[i], members[j]
        if orientation(a) == "a" or orientation(b) == "a":
            continue
        if overlaps(a.corners, b.corners, 2 * tol):
            c = (a.corners.mean(axis=0) + b.corners.mean(axis=0)) / 2
            raise BadInputError(source, (
                f"overlapping members near ({c[0]:.2f}, {c[1]:.2f}) in "
                f"(handles {', '.join(sorted(a.handles | b.handles)[:4])})"))
