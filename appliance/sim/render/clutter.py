"""Things around and on the frame: lumber stack, leaning boards, offcuts, tools, cables, cobots."""

from __future__ import annotations

import cv2
import numpy as np

from appliance.design.model import Component, Design
from appliance.sim.render.objects import (
    INCH,
    T_FLAT,
    W_FLAT,
    Z,
    box,
    ellipsoid,
    frame_axes,
    loose_board,
    prism,
    rect_corners,
    wood_params,
)
from appliance.sim.render.people import people, visitors  # noqa: F401  (re-exported for frame.py)
from appliance.sim.render.raster import Prim
from appliance.workcell import Workcell

PLASTICS = [(0.80, 0.12, 0.10), (0.95, 0.55, 0.05), (0.10, 0.50, 0.55), (0.90, 0.75, 0.05),
            (0.15, 0.30, 0.65), (0.12, 0.12, 0.13)]


def _paint(color: tuple[float, float, float] | np.ndarray, spec: float = 0.15) -> dict:
    return {"variant": 0, "offset": (0.0, 0.0), "tint": np.asarray(color, float), "spec": spec}


def scene_clutter(design: Design, installed: set[str], workcell: Workcell, seed: int,
                  tone: float) -> tuple[list[Prim], list[Prim]]:
    """The side stack of members still to install, and the clutter that stays where it is.

    Each group draws from its own stream, so the stack shrinking as members go in does not
    move the tools, offcuts, leaning boards and parked cobots from one frame to the next.
    """
    uninstalled = [c for c in design.components if c.component_id not in installed]
    stack = side_stack(uninstalled, workcell, np.random.default_rng([seed, 3]), tone)
    fixed = tools_and_offcuts(design, installed, workcell, np.random.default_rng([seed, 10]), tone)
    fixed += cobots(workcell, np.random.default_rng([seed, 11]))
    return stack, fixed


def side_stack(uninstalled: list[Component], workcell: Workcell, rng: np.random.Generator,
               tone: float) -> list[Prim]:
    """Members not yet installed, stacked flat on the floor beside the table."""
    t = workcell.table
    floor = -t.height_m
    x0, (y0, y1) = t.x_range[0], t.y_range
    below = rng.random() < 0.6
    y_start = y0 - rng.uniform(0.35, 0.55) if below else y1 + rng.uniform(0.35, 0.55)
    step = -(W_FLAT + 0.006) if below else (W_FLAT + 0.006)
    prims: list[Prim] = []
    x_start = x0 + rng.uniform(-0.2, 0.6)
    rows, row, cursor, layer = 4, 0, x_start, 0
    dunnage_z = floor + 0.09
    mid = y_start + step * (rows - 1) / 2
    for xd in (x_start + 0.4, x_start + 3.0, x_start + 5.6):  # dunnage under the stack
        prims += box(np.array([xd, mid, floor + 0.045]),
                     np.diag([0.045, abs(step) * rows / 2 + 0.05, 0.045]), "wood",
                     wood_params(rng, tone + 0.5))
    for comp in sorted(uninstalled, key=lambda c: -c.geometry.length):
        length = comp.geometry.length * INCH
        if cursor + length > x_start + 6.3:
            row += 1
            cursor = x_start
            if row >= rows:
                row, layer = 0, layer + 1
        cy = y_start + row * step
        cx = cursor + length / 2
        prims += loose_board(cx, cy, dunnage_z + layer * T_FLAT, length, rng.normal(0, 0.01), rng, tone)
        cursor += length + rng.uniform(0.02, 0.15)
    return prims


class HeightMap:
    """Top height (m) of the installed members over the design plane, on a 1 cm grid."""

    RES = 0.01

    def __init__(self, design: Design, installed: set[str], workcell: Workcell) -> None:
        (x0, x1), (y0, y1) = workcell.table.x_range, workcell.table.y_range
        self.origin = np.array([x0 - 1.0, y0 - 1.0])
        w = int((x1 - x0 + 2.0) / self.RES) + 1
        h = int((y1 - y0 + 2.0) / self.RES) + 1
        self.grid = np.zeros((h, w), np.float32)
        members = [c for c in design.components if c.component_id in installed]
        for comp in sorted(members, key=lambda c: c.geometry.z_range[1]):  # higher tops win
            poly = (np.asarray(comp.geometry.corners, float) * INCH - self.origin) / self.RES
            cv2.fillConvexPoly(self.grid, np.round(poly * 16).astype(np.int32),
                               float(comp.geometry.z_range[1] * INCH), shift=4)

    def at(self, pts: np.ndarray) -> float:
        """Highest member top under any of the points (0 = bare table)."""
        ij = np.round((np.asarray(pts, float) - self.origin) / self.RES).astype(int)
        h, w = self.grid.shape
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        if not ok.any():
            return 0.0
        return float(self.grid[ij[ok, 1], ij[ok, 0]].max())


def tools_and_offcuts(design: Design, installed: set[str], workcell: Workcell,
                      rng: np.random.Generator, tone: float) -> list[Prim]:
    """Offcuts and tools on the table and floor, leaning boards, cables and a bucket."""
    t = workcell.table
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    floor = -t.height_m
    prims: list[Prim] = []
    heights = HeightMap(design, installed, workcell)
    for _ in range(int(rng.integers(2, 7))):  # offcuts
        length = rng.uniform(0.15, 0.7)
        cx, cy, ang = rng.uniform(x0 + 0.3, x1 - 0.3), rng.uniform(y0 + 0.2, y1 - 0.2), rng.uniform(0, np.pi)
        fp = rect_corners(cx, cy, length, W_FLAT, ang)
        z0 = heights.at(np.vstack([fp, [[cx, cy]]]))
        prims += loose_board(cx, cy, z0, length, ang, rng, tone, on_edge=rng.random() < 0.3)
    kinds = ["nailer", "tape", "saw", "hammer", "square"]
    for _ in range(int(rng.integers(2, 6))):
        cx, cy, ang = rng.uniform(x0 + 0.2, x1 - 0.2), rng.uniform(y0 + 0.15, y1 - 0.15), rng.uniform(0, 2 * np.pi)
        kind = str(rng.choice(kinds))
        z0 = heights.at(rect_corners(cx, cy, 0.3, 0.2, ang))
        prims += _tool(kind, cx, cy, z0, ang, rng)
    for _ in range(int(rng.integers(1, 4))):  # boards leaning on the table's long edges
        side = rng.choice([-1, 1])
        x = rng.uniform(x0, x1)
        y_edge = y0 if side < 0 else y1
        foot = np.array([x + rng.normal(0, 0.1), y_edge + side * rng.uniform(0.25, 0.5), floor])
        top = np.array([x, y_edge + side * 0.04, rng.uniform(-0.1, 0.15)])
        d = top - foot
        axes = frame_axes(d)
        A = np.stack([axes[:, 0] * np.linalg.norm(d) / 2, axes[:, 1] * W_FLAT / 2,
                      axes[:, 2] * T_FLAT / 2], axis=1)
        prims += box((foot + top) / 2, A, "wood", wood_params(rng, tone))
    for _ in range(int(rng.integers(1, 4))):  # extension cords and air hoses
        on_table = rng.random() < 0.5
        z = 0.006 if on_table else floor + 0.006
        start = np.array([rng.uniform(x0, x1), y0 - 0.6 if rng.random() < 0.5 else y1 + 0.6])
        prims += _cable(start, z, rng, PLASTICS[int(rng.integers(len(PLASTICS)))], on_table,
                        heights, (x0, x1, y0, y1))
    for _ in range(int(rng.integers(0, 3))):  # buckets on the floor
        side = rng.choice([-1, 1])
        c = np.array([rng.uniform(x0 - 0.5, x1 + 0.5), (y0 - 0.6) if side < 0 else (y1 + 0.6)])
        prims += _bucket(c, floor, rng)
    return prims


def _tool(kind: str, cx: float, cy: float, z0: float, ang: float, rng: np.random.Generator) -> list[Prim]:
    """One hand tool from a few boxes, lying on a surface at z0."""
    u = np.array([np.cos(ang), np.sin(ang), 0.0])
    v = np.array([-u[1], u[0], 0.0])
    c = np.array([cx, cy, z0])
    color = PLASTICS[int(rng.integers(len(PLASTICS)))]
    black = (0.08, 0.08, 0.09)
    parts: list[tuple[np.ndarray, np.ndarray, str, dict]] = []
    if kind == "nailer":
        parts = [(c + 0.05 * Z, np.stack([0.17 * u, 0.045 * v, 0.05 * Z], 1), "paint", _paint(color)),
                 (c + 0.07 * u + 0.02 * Z + 0.1 * v, np.stack([0.04 * u, 0.02 * v, 0.02 * Z], 1), "paint", _paint(black)),
                 (c - 0.05 * u + 0.015 * Z - 0.05 * v, np.stack([0.15 * u, 0.015 * v, 0.015 * Z], 1), "steel", _paint((0.7, 0.7, 0.72), 0.3))]
    elif kind == "tape":
        parts = [(c + 0.03 * Z, np.stack([0.04 * u, 0.04 * v, 0.03 * Z], 1), "paint", _paint(color)),
                 (c + 0.035 * u + 0.03 * Z, np.stack([0.01 * u, 0.03 * v, 0.02 * Z], 1), "paint", _paint(black))]
    elif kind == "saw":
        parts = [(c + 0.005 * Z, np.stack([0.16 * u, 0.11 * v, 0.005 * Z], 1), "steel", _paint((0.75, 0.75, 0.78), 0.4)),
                 (c + 0.02 * v + 0.07 * Z, np.stack([0.12 * u, 0.05 * v, 0.06 * Z], 1), "paint", _paint(color)),
                 (c - 0.06 * v + 0.06 * Z, np.stack([0.09 * u, 0.02 * v, 0.06 * Z], 1), "paint", _paint((0.5, 0.5, 0.52)))]
    elif kind == "hammer":
        parts = [(c + 0.015 * Z, np.stack([0.16 * u, 0.015 * v, 0.015 * Z], 1), "paint", _paint(color)),
                 (c + 0.17 * u + 0.018 * Z, np.stack([0.02 * u, 0.06 * v, 0.018 * Z], 1), "steel", _paint((0.35, 0.35, 0.37), 0.4))]
    else:  # speed square: a thin triangle
        tri = np.array([c[:2], c[:2] + 0.18 * u[:2], c[:2] + 0.18 * v[:2]])
        return prism(tri, z0, z0 + 0.006, "paint", "paint", _paint((0.6, 0.62, 0.66), 0.5))
    out: list[Prim] = []
    for center, axes, mat, params in parts:
        out += box(center, axes, mat, params)
    return out


def _cable(start: np.ndarray, z: float, rng: np.random.Generator, color: tuple[float, float, float],
           on_table: bool, heights: HeightMap, bounds: tuple[float, float, float, float]) -> list[Prim]:
    """A cord snaking across a surface, as a chain of thin square tubes."""
    x0, x1, y0, y1 = bounds
    p = start.copy()
    heading = np.arctan2((y0 + y1) / 2 - p[1], rng.normal(0, 0.5))
    r = 0.006
    prims: list[Prim] = []
    for _ in range(int(rng.integers(15, 35))):
        heading += rng.normal(0, 0.35)
        q = p + 0.15 * np.array([np.cos(heading), np.sin(heading)])
        zz = z
        if on_table:
            zz = heights.at(np.array([p, q])) + r
        seg = np.r_[q - p, 0.0]
        axes = frame_axes(seg)
        A = np.stack([axes[:, 0] * 0.077, axes[:, 1] * r, axes[:, 2] * r], axis=1)
        prims += box(np.r_[(p + q) / 2, zz], A, "paint", _paint(color, 0.3), caster=False)
        p = q
    return prims


def _bucket(c: np.ndarray, floor: float, rng: np.random.Generator) -> list[Prim]:
    """A 5-gallon bucket: a 16-sided prism with a dark interior top."""
    ang = np.linspace(0, 2 * np.pi, 17)[:-1]
    r = 0.15
    ring = c + r * np.stack([np.cos(ang), np.sin(ang)], 1)
    color = [(0.95, 0.45, 0.08), (0.9, 0.9, 0.88), (0.12, 0.12, 0.12), (0.2, 0.35, 0.7)][int(rng.integers(4))]
    prims = prism(ring, floor, floor + 0.37, "paint", "paint", _paint(np.asarray(color) * 0.45), _paint(color))
    inner = c + 0.85 * r * np.stack([np.cos(ang), np.sin(ang)], 1)
    prims += prism(inner, floor, floor + 0.372, "paint", "paint", _paint(np.asarray(color) * 0.3))[:1]
    return prims


def cobots(workcell: Workcell, rng: np.random.Generator) -> list[Prim]:
    """Two or three cobot arms on pedestals beside the table, reaching over it."""
    t = workcell.table
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    floor = -t.height_m
    prims: list[Prim] = []
    grey = (0.78, 0.79, 0.80)
    cap = [(0.15, 0.35, 0.7), (0.2, 0.2, 0.22), (0.9, 0.45, 0.1)][int(rng.integers(3))]
    for k in range(int(rng.integers(2, 4))):
        side = -1 if k % 2 == 0 else 1
        bx = x0 + (x1 - x0) * (0.25 + 0.5 * rng.random())
        by = (y0 - 0.25) if side < 0 else (y1 + 0.25)
        base = np.array([bx, by, 0.1])
        ring = np.array([bx, by]) + 0.09 * np.stack([np.cos(np.linspace(0, 2 * np.pi, 13)[:-1]),
                                                       np.sin(np.linspace(0, 2 * np.pi, 13)[:-1])], 1)
        prims += prism(ring, floor, 0.1, "paint", "paint", _paint((0.3, 0.3, 0.32)))
        target = np.array([bx + rng.normal(0, 0.6), by - side * rng.uniform(0.4, 1.1), rng.uniform(0.2, 0.45)])
        shoulder = base + np.array([0, 0, 0.16])
        a, b = 0.43, 0.40
        d = target - shoulder
        dist = min(float(np.linalg.norm(d)), a + b - 0.02)
        d = d / np.linalg.norm(d) * dist
        cos_al = (a * a + dist * dist - b * b) / (2 * a * dist)
        al = np.arccos(np.clip(cos_al, -1, 1))
        axes = frame_axes(d)
        elbow = shoulder + a * (np.cos(al) * axes[:, 0] + np.sin(al) * np.array([0, 0, 1.0]))
        wrist = shoulder + d
        for p, q, rad in ((shoulder, elbow, 0.055), (elbow, wrist, 0.045)):
            seg = q - p
            fa = frame_axes(seg)
            A = np.stack([fa[:, 0] * np.linalg.norm(seg) / 2, fa[:, 1] * rad, fa[:, 2] * rad], 1)
            prims += box((p + q) / 2, A, "paint", _paint(grey, 0.3))
        for j, rad in ((shoulder, 0.075), (elbow, 0.065), (wrist, 0.055)):
            prims.append(ellipsoid(j, np.eye(3) * rad, "paint", _paint(cap, 0.4)))
        prims += box(wrist - np.array([0, 0, 0.07]), np.diag([0.04, 0.07, 0.04]), "paint", _paint((0.2, 0.2, 0.22)))
    return prims
