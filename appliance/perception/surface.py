"""True-position heights: the camera's depth resampled onto the design raster per top level.

A design cell (x, y) whose surface stands at height z is seen at the camera pixel where the
point (x, y, z) projects. Far from the image centre the same cell is seen up to several
inches apart at z = 0 and at z = 5.5 in, so one member-top plane is not enough: for every
distinct member-top level L (and the table, L = 0) the height image is sampled where a
surface at L would be seen. ``at[L]`` then says, per cell, "a surface stands here at L";
the surface height of a cell is the one of the highest level that is consistent.

The pose-dependent sampling maps are cached per camera pose (in a real cell the camera is
fixed, so they are built once).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.perception.depth_shift import depth_shift, edge_model
from appliance.perception.geometry import INCH, DesignRaster, PoseCache, height_above_table, project

_MAPS = PoseCache(32)


def level_maps(raster: DesignRaster, K: np.ndarray, T: np.ndarray,
               z_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixed-point cv2.remap maps (and the in-image mask) of the raster lifted to z = z_m."""
    import cv2

    key = (raster, round(z_m, 6))
    hit = _MAPS.get(key, K, T)
    if hit is not None:
        return hit  # type: ignore[return-value]
    xs = raster.x0 + (np.arange(raster.width) + 0.5) / raster.px_per_inch
    ys = raster.y1 - (np.arange(raster.height) + 0.5) / raster.px_per_inch
    gx, gy = np.meshgrid(xs * INCH, ys * INCH)
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z_m)], axis=1)
    uv = project(pts, K, T).astype(np.float32)
    mx = uv[:, 0].reshape(raster.height, raster.width)
    my = uv[:, 1].reshape(raster.height, raster.width)
    w, h = int(round(2 * K[0, 2])), int(round(2 * K[1, 2]))
    inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
    m1, m2 = cv2.convertMaps(mx, my, cv2.CV_16SC2, nninterpolation=True)
    _MAPS.put(key, K, T, (m1, m2, inside))
    return m1, m2, inside


def smoothed_height(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray,
                    consistency_m: float | None = None, min_support: float = 0.0) -> np.ndarray:
    """Height above the table (m) of every camera pixel, 5x5-median filtered; NaN = no depth.

    The median removes white noise and flying pixels at member edges; holes do not spread.
    ``consistency_m`` (the outdoor profile) also drops pixels whose raw height is farther
    than this from their 5x5 median, and ``min_support`` those whose 5x5 window has less
    than this share of valid depth (glare and dropout edges, where the median is a guess).
    """
    import cv2

    h = height_above_table(depth_m, K, T)
    valid = np.isfinite(h)
    # Fill holes with the 5x5 median of valid neighbours' stand-in (table height) so that
    # the median is not pulled by a hole's fill value more than by one outlier.
    filled = np.where(valid, h, np.float32(-0.05)).astype(np.float32)
    med = cv2.medianBlur(filled, 5)
    keep = valid
    if consistency_m is not None:
        keep = keep & (np.abs(filled - med) <= np.float32(consistency_m))
    if min_support > 0:
        support = cv2.boxFilter(valid.astype(np.float32), -1, (5, 5))
        keep = keep & (support >= np.float32(min_support))
    return np.where(keep, med, np.nan).astype(np.float32)


@dataclass
class Surface:
    """Per-level height rasters (m) and the per-cell surface height of a frame."""

    levels: list[float]  # metres, ascending, 0.0 first
    heights: dict[float, np.ndarray]  # level -> height sampled where a surface at L is seen
    at: dict[float, np.ndarray]  # level -> bool "a surface stands at L here"
    surface: np.ndarray  # height of the highest consistent level, else the top-level sample
    inside: np.ndarray  # cells the camera sees at all
    offset: tuple[int, int] = (0, 0)  # depth-to-colour shift removed, camera pixels
    eye_in: tuple[float, float, float] | None = None  # camera centre, design inches


def camera_centre_in(T: np.ndarray) -> tuple[float, float, float]:
    """The camera's centre in design coordinates (inches) from T_camera_design."""
    R, t = np.asarray(T, float)[:3, :3], np.asarray(T, float)[:3, 3]
    c = -R.T @ t / INCH
    return float(c[0]), float(c[1]), float(c[2])


def level_tolerance(level: float, levels: list[float], tol_m: float) -> float:
    """Half-gap tolerance around a level, at most ``tol_m``."""
    gaps = [abs(level - o) for o in levels if abs(level - o) > 1e-9]
    return min(tol_m, 0.5 * min(gaps)) if gaps else tol_m


_CELLS: dict[tuple, dict[float, np.ndarray]] = {}


def level_cells(design, raster: DesignRaster, grow_in: float = 1.0) -> dict[float, np.ndarray]:  # noqa: ANN001
    """Per member-top level (m), the cells where a surface at it can be seen: the footprints
    of the members with that top, grown by ``grow_in`` (boards lie a little off)."""
    import cv2

    from appliance.perception.geometry import fill_cells

    key = (id(design), tuple(design.ids()), raster, grow_in)
    hit = _CELLS.get(key)
    if hit is not None:
        return hit
    out: dict[float, np.ndarray] = {}
    for c in design.components:
        lv = round(c.geometry.z_range[1] * INCH, 5)
        m = out.setdefault(lv, np.zeros((raster.height, raster.width), np.uint8))
        fill_cells(m, raster.to_px(np.asarray(c.geometry.corners, float)))
    g = max(int(round(grow_in * raster.px_per_inch)), 0)
    cells = {lv: cv2.dilate(m, np.ones((2 * g + 1, 2 * g + 1), np.uint8)).astype(bool)
             for lv, m in out.items()}
    if len(_CELLS) > 8:
        _CELLS.clear()
    _CELLS[key] = cells
    return cells


def cell_tolerance(level: float, levels: list[float], tol_m: float,
                   cells: dict[float, np.ndarray] | None) -> float | np.ndarray:
    """The tolerance about a member-top level, per cell: half the gap to each other level
    that can be seen there (the table everywhere, another member top only where such
    members lie), at most ``tol_m``. Without ``cells`` (or for the table): one figure, the
    half gap to the nearest level anywhere on the design.

    A level elsewhere must not tighten it: in a 2x4 wall a 3.0 in header (two plies) lies
    beside 3.5 in king studs, and a half gap of 0.25 in there, well inside the depth noise,
    would read every stud of the wall as off its top.
    """
    if cells is None or level == 0.0:
        return level_tolerance(level, levels, tol_m)
    out: float | np.ndarray = level_tolerance(level, [0.0, level], tol_m)
    for other in levels:
        gap = 0.5 * abs(level - other)
        where = cells.get(other)
        if other == 0.0 or gap < 1e-9 or where is None or gap >= np.max(out):
            continue
        out = np.where(where, np.minimum(out, np.float32(gap)), out).astype(np.float32)
    return out


def shift_image(a: np.ndarray, dx: int, dy: int, fill: float) -> np.ndarray:
    """out[y, x] = a[y + dy, x + dx] (fill outside): a misregistration of (dx, dy) pixels removed."""
    if dx == 0 and dy == 0:
        return a
    out = np.full_like(a, fill)
    h, w = a.shape
    ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
    xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
    out[yd, xd] = a[ys, xs]
    return out


def measure_surface(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray, raster: DesignRaster,
                    tops_m: list[float], tol_m: float, expected_top: list[np.ndarray] | None = None,
                    low_tol_m: float | None = None, consistency_m: float | None = None,
                    min_support: float = 0.0,
                    cells: dict[float, np.ndarray] | None = None) -> Surface:
    """Sample the smoothed height image at every level and decide each cell's surface.

    ``expected_top`` (the design's top-level footprints, inches) lets the depth-to-colour
    shift be estimated and removed (:mod:`appliance.perception.depth_shift`); ``low_tol_m`` caps the tolerance below a member level (a side
    face seen obliquely stands just below the top, beside the member); ``consistency_m``
    and ``min_support`` mask inconsistent depth (see :func:`smoothed_height`); ``cells``
    (:func:`level_cells`) makes each member level's tolerance local (:func:`cell_tolerance`).
    """
    import cv2

    h_cam = smoothed_height(depth_m, K, T, consistency_m, min_support)
    levels = sorted({0.0} | {round(t, 5) for t in tops_m})
    eye = camera_centre_in(T)
    top = levels[-1]
    offset = (0, 0)
    if expected_top is not None:
        m1, m2, _ = level_maps(raster, K, T, top)
        raw_top = cv2.remap(h_cam, m1, m2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=float("nan"))
        tol = cell_tolerance(top, levels, tol_m, cells)
        with np.errstate(invalid="ignore"):
            at_top = np.abs(raw_top - np.float32(top)) <= tol
        offset = depth_shift(at_top, edge_model(expected_top, raster, K, T, top, eye))
        h_cam = shift_image(h_cam, offset[0], offset[1], float("nan"))
    raw = {}
    inside = None
    for lv in levels:
        m1, m2, ins = level_maps(raster, K, T, lv)
        if lv == top and expected_top is not None and offset == (0, 0):
            raw[lv] = raw_top
        else:
            raw[lv] = cv2.remap(h_cam, m1, m2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                                borderValue=float("nan"))
        inside = ins if inside is None else inside | ins
    heights, at = {}, {}
    for lv in levels:
        hl = raw[lv]
        tol = cell_tolerance(lv, levels, tol_m, cells)
        lo = tol if low_tol_m is None or lv == 0.0 else np.minimum(tol, np.float32(low_tol_m))
        with np.errstate(invalid="ignore"):
            d = hl - np.float32(lv)
            ok = (d <= tol) & (d >= -lo)
        heights[lv], at[lv] = hl, ok
    top = levels[-1]
    surface = heights[top].copy()
    for lv in levels:
        np.copyto(surface, heights[lv], where=at[lv])
    assert inside is not None  # levels always hold 0.0
    return Surface(levels, heights, at, surface, inside, offset, eye)
