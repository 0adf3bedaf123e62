"""Plane geometry and camera projection helpers of the geometric agent (design inches)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from appliance.camera.frame import CameraInfo, Frame

INCH = 0.0254


def poly_area(pts: np.ndarray) -> float:
    """Area of a simple polygon (shoelace), square inches."""
    return float(abs(cv2.contourArea(np.asarray(pts, dtype=np.float32))))


def convex(pts: np.ndarray) -> np.ndarray:
    """The convex hull of a point set as float32 (what cv2's polygon routines expect)."""
    return cv2.convexHull(np.asarray(pts, dtype=np.float32)).reshape(-1, 2)


def intersection_area(a: np.ndarray, b: np.ndarray) -> float:
    """Overlap area of two convex polygons (float32 hulls)."""
    area, _ = cv2.intersectConvexConvex(a, b)
    return float(max(area, 0.0))


def angle_diff(a: float, b: float) -> float:
    """Difference of two undirected line angles in degrees, in [0, 90]."""
    d = abs((a - b) % 180.0)
    return min(d, 180.0 - d)


def axis_offsets(point: np.ndarray, center: np.ndarray, angle_deg: float) -> tuple[float, float]:
    """(along-axis, perpendicular) offsets of a point from a line through center at angle."""
    t = math.radians(angle_deg)
    u = np.array([math.cos(t), math.sin(t)])
    d = np.asarray(point, dtype=float) - np.asarray(center, dtype=float)
    along = float(d @ u)
    perp = float(d[0] * -u[1] + d[1] * u[0])
    return along, perp


def project(camera: CameraInfo, pts_in: np.ndarray, z_in: float | np.ndarray) -> np.ndarray:
    """Design points (inches, at height z_in) to pixel coordinates (N, 2)."""
    pts = np.asarray(pts_in, dtype=float).reshape(-1, 2)
    z = np.broadcast_to(np.asarray(z_in, dtype=float), (len(pts),))
    world = np.column_stack([pts * INCH, z * INCH, np.ones(len(pts))])
    cam = world @ camera.T().T
    zc = np.where(np.abs(cam[:, 2]) < 1e-9, 1e-9, cam[:, 2])
    u = camera.fx * cam[:, 0] / zc + camera.cx
    v = camera.fy * cam[:, 1] / zc + camera.cy
    return np.column_stack([u, v])


def heights_at(frame: Frame, pts_in: np.ndarray, z_in: float | np.ndarray) -> np.ndarray:
    """Measured height above the table (inches) at design points; NaN without depth."""
    cam = frame.camera
    px = project(cam, pts_in, z_in)
    h, w = frame.depth.shape
    u = np.round(px[:, 0]).astype(int)
    v = np.round(px[:, 1]).astype(int)
    out = np.full(len(px), np.nan)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not inside.any():
        return out
    d = frame.depth[v[inside], u[inside]].astype(float) * cam.depth_scale
    ok = d > 0
    uu, vv, dd = u[inside][ok], v[inside][ok], d[ok]
    pc = np.column_stack([(uu - cam.cx) / cam.fx * dd, (vv - cam.cy) / cam.fy * dd, dd,
                          np.ones(len(dd))])
    world = pc @ np.linalg.inv(cam.T()).T
    idx = np.flatnonzero(inside)[ok]
    out[idx] = world[:, 2] / INCH
    return out


def rect_axis(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(centre, unit long axis, length, width) of a 4-corner rectangle."""
    c = np.asarray(corners, dtype=float)
    e1, e2 = c[1] - c[0], c[2] - c[1]
    l1, l2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    axis = e1 / max(l1, 1e-9) if l1 >= l2 else e2 / max(l2, 1e-9)
    return c.mean(axis=0), axis, max(l1, l2), min(l1, l2)
