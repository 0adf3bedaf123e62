"""Small planar geometry helpers for convex member footprints (inches)."""

from __future__ import annotations

import numpy as np


def polygon_area(pts: np.ndarray) -> float:
    """Unsigned area of a simple polygon (shoelace)."""
    x, y = pts[:, 0], pts[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def ccw(pts: np.ndarray) -> np.ndarray:
    """The same polygon with counter-clockwise vertex order."""
    x, y = pts[:, 0], pts[:, 1]
    signed = np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))
    return pts if signed >= 0 else pts[::-1].copy()


def _axes(poly: list) -> list[tuple[float, float]]:
    out = []
    n = len(poly)
    for k in range(n if n > 2 else 1):
        ex = poly[(k + 1) % n][0] - poly[k][0]
        ey = poly[(k + 1) % n][1] - poly[k][1]
        norm = (ex * ex + ey * ey) ** 0.5
        if norm > 1e-12:
            out.append((-ey / norm, ex / norm))
    return out


def separation(a: np.ndarray, b: np.ndarray) -> float:
    """Signed SAT separation of two convex polygons (or segments): > 0 gap, < 0 penetration."""
    pa = a.tolist() if isinstance(a, np.ndarray) else a
    pb = b.tolist() if isinstance(b, np.ndarray) else b
    best = -float("inf")
    for ax, ay in _axes(pa) + _axes(pb):
        da = [x * ax + y * ay for x, y in pa]
        db = [x * ax + y * ay for x, y in pb]
        gap = max(min(db) - max(da), min(da) - max(db))
        if gap > best:
            best = gap
    return best


def touches(a: np.ndarray, b: np.ndarray, tol: float = 0.01) -> bool:
    """Footprints touch or overlap (within tol)."""
    return separation(a, b) <= tol


def overlaps(a: np.ndarray, b: np.ndarray, depth: float = 0.01) -> bool:
    """Interiors overlap by more than `depth` along every axis."""
    return separation(a, b) < -depth


def same_polygon(a: np.ndarray, b: np.ndarray, tol: float = 0.01) -> bool:
    """Same vertex set within tol (any order)."""
    if len(a) != len(b):
        return False
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return bool(np.all(d.min(axis=1) <= tol) and np.all(d.min(axis=0) <= tol))


def y_span_at(poly: np.ndarray, x: float) -> tuple[float, float] | None:
    """The [ymin, ymax] cross-section of a convex polygon on the vertical line at x."""
    ys = []
    n = len(poly)
    for k in range(n):
        (x0, y0), (x1, y1) = poly[k], poly[(k + 1) % n]
        if abs(x1 - x0) < 1e-12:
            if abs(x - x0) < 1e-9:
                ys.extend([y0, y1])
            continue
        t = (x - x0) / (x1 - x0)
        if -1e-9 <= t <= 1 + 1e-9:
            ys.append(y0 + t * (y1 - y0))
    if not ys:
        return None
    return (min(ys), max(ys))
