"""Topology-aware refinement (paper Sec. III-C-2): merge, filter, de-duplicate, in design inches.

Rectangles are (4, 2) corner arrays in design inches. ``coverage(corners)`` returns the share
of a polygon that the lumber mask covers; the design gives the member footprints, widths and
lengths the checks are derived from.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from appliance.design.model import Design
from appliance.perception.primitives import min_area_rect

Coverage = Callable[[np.ndarray], float]


@dataclass(frozen=True)
class Shape:
    """Centre, long-axis length and width (inches) and long-axis angle (degrees, [0, 180))."""

    center: tuple[float, float]
    length: float
    width: float
    angle: float


def shape_of(corners: np.ndarray) -> Shape:
    """The centre, length, width and orientation of a rectangle or parallelogram."""
    c = np.asarray(corners, dtype=float)
    e1, e2 = c[1] - c[0], c[2] - c[1]
    l1, l2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    long_edge = e1 if l1 >= l2 else e2
    length = max(l1, l2)
    area = polygon_area(c)
    width = area / length if length > 0 else 0.0
    ang = float(np.degrees(np.arctan2(long_edge[1], long_edge[0])) % 180.0)
    cx, cy = c.mean(axis=0)
    return Shape((float(cx), float(cy)), length, width, ang)


def polygon_area(c: np.ndarray) -> float:
    """Area of a simple polygon (shoelace)."""
    import cv2

    return float(cv2.contourArea(np.asarray(c, dtype=np.float32).reshape(-1, 1, 2)))


def intersection(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray | None]:
    """Area and polygon of the intersection of two convex polygons."""
    import cv2

    area, poly = cv2.intersectConvexConvex(a.astype(np.float32), b.astype(np.float32))
    if area <= 0 or poly is None:
        return 0.0, None
    return float(area), poly.reshape(-1, 2).astype(float)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two convex polygons."""
    if (a[:, 0].max() < b[:, 0].min() or b[:, 0].max() < a[:, 0].min()
            or a[:, 1].max() < b[:, 1].min() or b[:, 1].max() < a[:, 1].min()):
        return 0.0
    inter, _ = intersection(a, b)
    union = polygon_area(a) + polygon_area(b) - inter
    return inter / union if union > 0 else 0.0


def _angle_gap(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


_FOOTPRINTS: dict[tuple, list[tuple[str, np.ndarray]]] = {}


def footprints(design: Design) -> list[tuple[str, np.ndarray]]:
    """Design footprints (id, corners), one per distinct footprint (stacked layers share one)."""
    key = (id(design), tuple(design.ids()))
    if key in _FOOTPRINTS:
        return _FOOTPRINTS[key]
    out: list[tuple[str, np.ndarray]] = []
    for comp in design.components:
        poly = np.asarray(comp.geometry.corners, dtype=float)
        if any(iou(poly, other) > 0.9 for _, other in out):
            continue
        out.append((comp.component_id, poly))
    if len(_FOOTPRINTS) > 8:
        _FOOTPRINTS.clear()
    _FOOTPRINTS[key] = out
    return out


def merge_fragments(rects: list[np.ndarray], design_polys: list[tuple[str, np.ndarray]],
                    coverage: Coverage, width_tol: float, max_gap: float,
                    min_coverage: float = 0.6) -> list[np.ndarray]:
    """Merge collinear pieces of one member (occlusion, crossings) into one rectangle."""
    rects = list(rects)
    changed = True
    while changed:
        changed = False
        shapes = [shape_of(r) for r in rects]
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                if _mergeable(rects[i], rects[j], shapes[i], shapes[j], design_polys,
                              width_tol, max_gap):
                    merged = min_area_rect(np.concatenate([rects[i], rects[j]]))
                    if coverage(merged) >= min_coverage:
                        rects[i] = merged
                        del rects[j]
                        changed = True
                        break
            if changed:
                break
    return rects


def _mergeable(a: np.ndarray, b: np.ndarray, sa: Shape, sb: Shape,
               design_polys: list[tuple[str, np.ndarray]], width_tol: float,
               max_gap: float) -> bool:
    if _angle_gap(sa.angle, sb.angle) > 4 or abs(sa.width - sb.width) > width_tol:
        return False
    th = np.radians(sa.angle)
    d = np.array([np.cos(th), np.sin(th)])
    nrm = np.array([-d[1], d[0]])
    delta = np.subtract(sb.center, sa.center)
    if abs(float(delta @ nrm)) > 0.5 * min(width_tol, sa.width, sb.width):
        return False
    gap = abs(float(delta @ d)) - (sa.length + sb.length) / 2
    if gap <= max_gap:
        return True
    for _, poly in design_polys:  # both pieces inside one design member: same member
        ia, _ = intersection(a, poly)
        ib, _ = intersection(b, poly)
        if ia >= 0.7 * polygon_area(a) and ib >= 0.7 * polygon_area(b):
            return True
    return False


def merge_side_by_side(rects: list[np.ndarray], design_polys: list[tuple[str, np.ndarray]],
                       width_tol: float) -> list[np.ndarray]:
    """Merge parallel pieces lying side by side on one design member, each narrower than
    it, into one rectangle where together they are its width (a wide header read as two
    strips); pieces that together are not that wide stay as they are."""
    rects = list(rects)
    for _, poly in design_polys:
        ps = shape_of(poly)
        group = [i for i, r in enumerate(rects)
                 if _angle_gap(shape_of(r).angle, ps.angle) <= 5
                 and shape_of(r).width < ps.width - width_tol
                 and intersection(r, poly)[0] >= 0.7 * polygon_area(r)]
        if len(group) < 2:
            continue
        merged = min_area_rect(np.concatenate([rects[i] for i in group]))
        ms = shape_of(merged)
        if (abs(ms.width - ps.width) <= width_tol and _angle_gap(ms.angle, ps.angle) <= 5
                and ms.length <= ps.length + 2 * width_tol + ps.width):
            rects = [r for i, r in enumerate(rects) if i not in group] + [merged]
    return rects


def member_sizes(design: Design) -> list[tuple[float, float]]:
    """(width, length) of every design member, inches (width = area / length)."""
    return [(shape_of(np.asarray(c.geometry.corners)).width,
             shape_of(np.asarray(c.geometry.corners)).length) for c in design.components]


def plausible(rect: np.ndarray, sizes: list[tuple[float, float]], width_tol: float,
              min_length: float) -> bool:
    """Some design member has this rectangle's width and at least its length (a rectangle
    around a member whose ends are cut at an angle, a brace, runs up to a width longer)."""
    s = shape_of(rect)
    if s.length < min_length:
        return False
    return any(abs(s.width - w) <= width_tol and s.length <= length + 2 * width_tol + w
               for w, length in sizes)


def dedupe(rects: list[np.ndarray], width_tol: float) -> list[np.ndarray]:
    """Drop rectangles that repeat a larger one (same width, lying inside it)."""
    order = sorted(range(len(rects)), key=lambda i: -polygon_area(rects[i]))
    kept: list[np.ndarray] = []
    for i in order:
        r = rects[i]
        s = shape_of(r)
        area = polygon_area(r)
        dup = False
        for k in kept:
            inter, _ = intersection(r, k)
            if inter >= 0.85 * area and abs(shape_of(k).width - s.width) <= width_tol:
                dup = True
                break
        if not dup:
            kept.append(r)
    return kept
