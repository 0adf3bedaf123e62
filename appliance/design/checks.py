"""Consistency checks on reconstructed members: the frame cluster and bad drawings."""

from __future__ import annotations

import logging

import numpy as np

from appliance.design.classify import orientation
from appliance.design.geometry import overlaps, touches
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
