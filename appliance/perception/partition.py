"""Rectangles by partitioning the height mask along the design (the product pipeline).

Camera and design are registered, so each design member's footprint says where its top face
would be and at which height. For every member the cells of its footprint (minus the parts
that crossing members share) are tested at the member's own top level; when the footprint's
core (shrunk away from the edges, where depth smears and neighbours bleed in) is covered
enough, a rectangle is fitted to the level cells it holds, split at the design's boundaries.
Cells above the table that no detected member explains become blobs of their own; a blob is
kept as a rectangle (for the Filter agent to reject) only when its shape, scale, height and
flatness are those of some design member.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.design.model import Design
from appliance.perception.geometry import INCH, DesignRaster, fill_cells
from appliance.perception.refinement import shape_of
from appliance.perception.surface import Surface, level_tolerance


@dataclass
class Footprint:
    """One member on the raster: its level, cells, core cells and local axis coordinates."""

    component_id: str
    corners: np.ndarray  # design inches (4, 2)
    top_m: float
    cells: np.ndarray  # flat indices of the exclusive footprint
    core: np.ndarray  # flat indices of the exclusive footprint's core
    u: np.ndarray  # along-axis coordinate (inches) of ``cells``
    u_range: tuple[float, float]
    axis: np.ndarray  # unit long axis (design inches)
    origin: np.ndarray


_CACHE: dict[tuple, list[Footprint]] = {}


def _fill(raster: DesignRaster, corners: np.ndarray) -> np.ndarray:

    m = np.zeros((raster.height, raster.width), np.uint8)
    return fill_cells(m, raster.to_px(corners))


def footprints(design: Design, raster: DesignRaster, core_in: float = 0.5) -> list[Footprint]:
    """The members' exclusive footprints on the raster (cached per design and raster)."""
    import cv2

    key = (id(design), tuple(design.ids()), raster, core_in)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    comps = list(design.components)
    fills = [_fill(raster, np.asarray(c.geometry.corners, float)).astype(bool) for c in comps]
    r = max(int(round(core_in * raster.px_per_inch)), 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    xs = raster.x0 + (np.arange(raster.width) + 0.5) / raster.px_per_inch
    ys = raster.y1 - (np.arange(raster.height) + 0.5) / raster.px_per_inch
    out = []
    for i, c in enumerate(comps):
        m = fills[i]
        area = m.sum()
        others = np.zeros_like(m)
        for j, om in enumerate(fills):
            if j != i:
                inter = (m & om).sum()
                if inter and inter < 0.9 * max(area, om.sum()):  # a crossing member
                    others |= om
        excl = m & ~others
        if excl.sum() < 0.2 * area:
            excl = m
        core = cv2.erode(excl.astype(np.uint8), kernel).astype(bool)
        if core.sum() < 0.1 * excl.sum():
            core = excl
        corners = np.asarray(c.geometry.corners, float)
        s = shape_of(corners)
        a = np.array([np.cos(np.radians(s.angle)), np.sin(np.radians(s.angle))])
        cells = np.flatnonzero(excl)
        rows, cols = np.divmod(cells, raster.width)
        u = (xs[cols] - s.center[0]) * a[0] + (ys[rows] - s.center[1]) * a[1]
        cu = (corners - np.asarray(s.center)) @ a
        out.append(Footprint(c.component_id, corners, c.geometry.z_range[1] * INCH, cells,
                             np.flatnonzero(core), u, (float(cu.min()), float(cu.max())), a,
                             np.asarray(s.center, float)))
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = out
    return out


_LEVEL_CACHE: dict[tuple, np.ndarray] = {}


def level_mask(design: Design, raster: DesignRaster, top_m: float) -> np.ndarray:
    """Union of the footprints of the members whose top is at ``top_m`` (cached)."""
    key = (id(design), tuple(design.ids()), raster, round(top_m, 5))
    hit = _LEVEL_CACHE.get(key)
    if hit is None:
        hit = np.zeros((raster.height, raster.width), bool)
        for c in design.components:
            if abs(c.geometry.z_range[1] * INCH - top_m) < 1e-4:
                hit |= _fill(raster, np.asarray(c.geometry.corners, float)).astype(bool)
        if len(_LEVEL_CACHE) > 8:
            _LEVEL_CACHE.clear()
        _LEVEL_CACHE[key] = hit
    return hit


def _clip_along(fp: Footprint, u0: float, u1: float) -> np.ndarray:
    """The footprint cut to the along-axis range [u0, u1] (a 4-corner rectangle)."""
    import cv2

    lo, hi = fp.u_range
    if u0 <= lo + 1e-6 and u1 >= hi - 1e-6:
        return fp.corners
    n = np.array([-fp.axis[1], fp.axis[0]])
    big = 1e3
    slab = np.array([fp.origin + u0 * fp.axis - big * n, fp.origin + u1 * fp.axis - big * n,
                     fp.origin + u1 * fp.axis + big * n, fp.origin + u0 * fp.axis + big * n])
    area, poly = cv2.intersectConvexConvex(fp.corners.astype(np.float32), slab.astype(np.float32))
    if area <= 0 or poly is None:
        return fp.corners
    poly = poly.reshape(-1, 2).astype(float)
    if len(poly) == 4:
        return poly
    box = cv2.boxPoints(cv2.minAreaRect(poly.astype(np.float32)))
    return np.asarray(box, float)


def member_rectangles(fps: list[Footprint], surf: Surface, min_coverage: float = 0.5,
                      end_snap_in: float = 1.5, placed: dict[str, np.ndarray] | None = None
                      ) -> list[tuple[str, np.ndarray]]:
    """(component id, corners) of every member whose core stands at its top level.

    ``placed``: members found off their footprints by the registration, as they lie
    (their rectangle is that footprint, whatever the design footprint shows).
    """
    out = []
    placed = placed or {}
    for fp in fps:
        if fp.component_id in placed:
            out.append((fp.component_id, np.asarray(placed[fp.component_id], float)))
            continue
        at = surf.at[min(surf.levels, key=lambda lv: abs(lv - fp.top_m))].ravel()
        if fp.core.size == 0 or at[fp.core].mean() < min_coverage:
            continue
        u = fp.u[at[fp.cells]]
        if u.size < 4:
            continue
        u0, u1 = np.percentile(u, [1.0, 99.0])
        lo, hi = fp.u_range
        u0 = lo if u0 - lo <= end_snap_in else u0
        u1 = hi if hi - u1 <= end_snap_in else u1
        out.append((fp.component_id, _clip_along(fp, float(u0), float(u1))))
    return out


@dataclass(frozen=True)
class MemberShape:
    """A design member's width (in), length range and top height (m)."""

    width: float
    length: float
    top_m: float


def member_shapes(design: Design) -> list[MemberShape]:
    """The distinct (width, length, top) of the design's members."""
    seen = {}
    for c in design.components:
        s = shape_of(np.asarray(c.geometry.corners, float))
        key = (round(s.width, 2), round(s.length, 1), round(c.geometry.z_range[1], 2))
        seen[key] = MemberShape(s.width, s.length, c.geometry.z_range[1] * INCH)
    return list(seen.values())


def foreign_rectangles(surf: Surface, raster: DesignRaster, explained: np.ndarray,
                       region: np.ndarray, shapes: list[MemberShape], *, table_tol_m: float,
                       width_tol_in: float, min_length_in: float, tol_m: float,
                       max_spread_m: float = 0.035) -> list[np.ndarray]:
    """Rectangles of unexplained blobs above the table that look like some design member."""
    import cv2

    levels = surf.levels
    occupied = np.zeros(explained.shape, bool)
    for lv in levels[1:]:
        occupied |= surf.at[lv]
    h = surf.surface
    with np.errstate(invalid="ignore"):
        occupied |= h > table_tol_m
    cand = (occupied & region & ~explained).astype(np.uint8)
    cand = cv2.morphologyEx(cand, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(cand, connectivity=8)
    ppi = raster.px_per_inch
    min_area = 0.8 * min(s.width for s in shapes) * min_length_in * ppi * ppi
    out = []
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < min_area:
            continue
        x, y, w, hh = stats[i, :4]
        sub = labels[y:y + hh, x:x + w] == i
        pts = (np.column_stack(np.nonzero(sub)[::-1]) + [x, y]).astype(np.float32)
        (cx, cy), (a, b), ang = cv2.minAreaRect(pts)
        length, width = max(a, b) / ppi, min(a, b) / ppi
        fill = stats[i, cv2.CC_STAT_AREA] / max(a * b, 1.0)
        hv = h[y:y + hh, x:x + w][sub]
        hv = hv[np.isfinite(hv)]
        if fill < 0.7 or hv.size < 0.5 * sub.sum():
            continue
        med = float(np.median(hv))
        spread = float(np.percentile(hv, 90) - np.percentile(hv, 10))
        ok = any(abs(width - s.width) <= width_tol_in and min_length_in <= length
                 <= s.length + 2 * width_tol_in
                 and abs(med - s.top_m) <= level_tolerance(s.top_m, levels, tol_m)
                 for s in shapes)
        if ok and spread <= max_spread_m:
            box = cv2.boxPoints(((cx, cy), (a, b), ang))
            out.append(raster.to_design(box))
    return out
