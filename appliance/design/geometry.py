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


def _axes(poly: np.ndarray) -> list[np.ndarray]:
    out = []
    n = len(poly)
    for k in range(n if n > 2 else 1):
        e = poly[(k + 1) % n] - poly[k]
        norm = float(np.hypot(e[0], e[1]))
        if norm > 1e-12:
            out.append(np.array([-e[1], e[0]]) / norm)
    return out


def separation(a: np.ndarray, b: np.ndarray) -> float:
    """Signed SAT separation of two convex polygons (or segments): > 0 gap, < 0 penetration."""
    best = -np.inf
    for axis in _axes(a) + _axes(b):
        pa, pb = a @ axis, b @ axis
        gap = max(pb.min() - pa.max(), pa.min() - pb.max())
        best = max(best, gap)
    return float(best)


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
