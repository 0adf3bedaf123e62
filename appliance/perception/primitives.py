"""Geometric primitives (paper Sec. III-C-2): gradient, Canny, Hough, merging, rectangles.

All functions work on raster pixel coordinates (col, row); segments are rows
``[x1, y1, x2, y2]``; rectangles are (4, 2) corner arrays.
"""

from __future__ import annotations

import numpy as np


def edge_map(mask: np.ndarray) -> np.ndarray:
    """The member boundaries: morphological gradient of the lumber mask, thinned to one pixel.

    The paper runs Canny on the gradient; on members only a few pixels wide Canny's
    non-maximum suppression merges the two borders of the gradient band and drops a side,
    so the band's inner border is used: on a binary mask it is the edge set Canny aims for,
    one pixel per boundary, on the member's own border pixels.
    """
    import cv2

    m = mask.astype(np.uint8) * 255
    kernel = np.ones((3, 3), np.uint8)
    grad = cv2.morphologyEx(m, cv2.MORPH_GRADIENT, kernel)
    inner = (grad > 0) & (m > 0)
    return (inner * 255).astype(np.uint8)


def edge_polarity(mask: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
    """Direction of the mask's outward normal, in 8 sectors of 45 degrees (255: not computed).

    With ``edges`` only the edge pixels are evaluated (the rest is never looked at).
    """
    import cv2

    m = mask.astype(np.uint8)
    gx = cv2.Sobel(m, cv2.CV_16S, 1, 0, ksize=5)
    gy = cv2.Sobel(m, cv2.CV_16S, 0, 1, ksize=5)
    out = np.full(mask.shape, 255, np.uint8)
    sel = (edges > 0) if edges is not None else np.ones(mask.shape, bool)
    # Outward normal = minus the gradient of the mask (the mask falls off going out).
    ang = np.degrees(np.arctan2(-gy[sel].astype(np.float32), -gx[sel].astype(np.float32))) % 360
    sectors = (np.floor((ang + 22.5) / 45.0).astype(np.int32) % 8).astype(np.uint8)
    flat = (gx[sel] == 0) & (gy[sel] == 0)
    sectors[flat] = 255
    out[sel] = sectors
    return out


def hough_segments(edges: np.ndarray, min_length_px: float, max_gap_px: float,
                   threshold: int = 20, polarity: np.ndarray | None = None) -> np.ndarray:
    """Probabilistic Hough line segments of an edge map, (N, 4) float.

    With ``polarity`` (see :func:`edge_polarity`) the transform runs once per pair of
    normal window, so a line never joins the two opposite edges of a thin
    member (a long, slightly slanted "line" across a plate).
    """
    import cv2

    def run(img: np.ndarray) -> np.ndarray:
        lines = cv2.HoughLinesP(img, 1, np.pi / 180, threshold, minLineLength=min_length_px,
                                maxLineGap=max_gap_px)
        return np.zeros((0, 4)) if lines is None else lines.reshape(-1, 4).astype(float)

    if polarity is None:
        return run(edges)
    on = edges > 0
    parts = []
    for s in (0, 2, 4, 6):  # normal windows of 135 degrees centred on the axes
        sel = on & ((polarity == s) | (polarity == (s + 1) % 8) | (polarity == (s + 7) % 8))
        if sel.sum() >= threshold:
            parts.append(run(sel.astype(np.uint8) * 255))
    return np.concatenate(parts) if parts else np.zeros((0, 4))


def _angle(seg: np.ndarray) -> np.ndarray:
    """Undirected angle of segments in [0, pi)."""
    return np.mod(np.arctan2(seg[:, 3] - seg[:, 1], seg[:, 2] - seg[:, 0]), np.pi)


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.abs(a - b) % np.pi
    return np.minimum(d, np.pi - d)


def interior_side(segs: np.ndarray, mask: np.ndarray, probe_px: float = 2.0) -> np.ndarray:
    """For each segment, on which side of it (+1 / -1 along its normal) the lumber lies (0: both)."""
    h, w = mask.shape
    ang = _angle(segs)
    nrm = np.stack([-np.sin(ang), np.cos(ang)], axis=1)
    out = np.zeros(len(segs), int)
    for f in (0.25, 0.5, 0.75):
        mid = segs[:, :2] * (1 - f) + segs[:, 2:] * f
        votes = []
        for sgn in (1, -1):
            p = np.round(mid + sgn * probe_px * nrm).astype(int)
            ok = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
            v = np.zeros(len(segs), bool)
            v[ok] = mask[p[ok, 1], p[ok, 0]]
            votes.append(v)
        out += votes[0].astype(int) - votes[1].astype(int)
    return np.sign(out)


def merge_collinear(segs: np.ndarray, angle_tol_deg: float = 3.0, offset_px: float = 2.5,
                    gap_px: float = 8.0, mask: np.ndarray | None = None) -> np.ndarray:
    """Merge nearly collinear segments that overlap or nearly touch into single lines.

    With ``mask``, only segments with lumber on the same side merge (never the two edges
    of one thin member).
    """
    n = len(segs)
    if n == 0:
        return segs.reshape(0, 4)
    ang = _angle(segs)
    side = interior_side(segs, mask) if mask is not None else np.zeros(n, int)
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    tol = np.radians(angle_tol_deg)
    order = np.argsort(-length)
    for ii, i in enumerate(order):
        d = np.array([np.cos(ang[i]), np.sin(ang[i])])
        nrm = np.array([-d[1], d[0]])
        p = segs[i, :2]
        others = order[ii + 1:]
        if others.size == 0:
            break
        ok = _angle_diff(ang[others], ang[i]) <= tol
        ends = np.concatenate([segs[others, :2], segs[others, 2:]], axis=0) - p
        off = np.abs(ends @ nrm).reshape(2, -1).max(axis=0)
        t = (ends @ d).reshape(2, -1)
        lo, hi = t.min(axis=0), t.max(axis=0)
        own = sorted([0.0, float((segs[i, 2:] - p) @ d)])  # d may point either way
        gap = np.maximum(lo - own[1], own[0] - hi)
        nrm_o = np.stack([-np.sin(ang[others]), np.cos(ang[others])], axis=1)
        side_o = side[others] * np.sign(nrm_o @ nrm)  # normals flip across the 0/180 wrap
        ok &= (off <= offset_px) & (gap <= gap_px) & (side_o == side[i])
        for j in others[ok]:
            parent[find(j)] = find(i)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    out = []
    for members in groups.values():
        s = segs[members]
        w = np.concatenate([length[members], length[members]])
        pts = np.concatenate([s[:, :2], s[:, 2:]], axis=0)
        centre = np.average(pts, axis=0, weights=w)
        cov = np.cov((pts - centre).T, aweights=w)
        d = np.linalg.eigh(cov)[1][:, -1]
        nrm = np.array([-d[1], d[0]])
        t = pts @ d
        off = float(centre @ nrm)
        a, b = t.min() * d + off * nrm, t.max() * d + off * nrm
        # Edge pixels are the member's border pixels: the true edge is half a pixel outward.
        shift = -0.5 * float(np.sign(np.mean(side[members] * np.sign(
            np.stack([-np.sin(ang[members]), np.cos(ang[members])], axis=1) @ nrm)))) * nrm
        out.append([a[0] + shift[0], a[1] + shift[1], b[0] + shift[0], b[1] + shift[1]])
    return np.array(out, dtype=float)


def snap_angles(lines: np.ndarray, angles_deg: list[float], tol_deg: float = 3.0) -> np.ndarray:
    """Rotate each line about its midpoint onto the nearest expected orientation within tol.

    In the design raster the members' orientations are known (the design's own angles), so
    Hough's angular noise on short edges is removed without moving the line.
    """
    if len(lines) == 0 or not angles_deg:
        return lines
    out = lines.copy()
    ang = np.degrees(_angle(lines))
    targets = np.array(angles_deg, dtype=float) % 180.0
    diff = np.abs(ang[:, None] - targets[None, :]) % 180.0
    diff = np.minimum(diff, 180.0 - diff)
    best = np.argmin(diff, axis=1)
    for k in np.flatnonzero(diff[np.arange(len(lines)), best] <= tol_deg):
        mid = (lines[k, :2] + lines[k, 2:]) / 2
        half = np.hypot(*(lines[k, 2:] - lines[k, :2])) / 2
        th = np.radians(targets[best[k]])
        d = np.array([np.cos(th), np.sin(th)])
        out[k, :2], out[k, 2:] = mid - half * d, mid + half * d
    return out


def polygon_coverage(mask: np.ndarray, corners: np.ndarray) -> float:
    """Share of the pixels inside a polygon (raster px) that are set in the mask."""
    import cv2

    h, w = mask.shape
    x0, y0 = np.floor(corners.min(axis=0)).astype(int)
    x1, y1 = np.ceil(corners.max(axis=0)).astype(int) + 1
    x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1c <= x0c or y1c <= y0c:
        return 0.0
    roi = np.zeros((y1c - y0c, x1c - x0c), np.uint8)
    cv2.fillPoly(roi, [np.round(corners - [x0c, y0c]).astype(np.int32)], 1)
    n = int(roi.sum())
    return float(mask[y0c:y1c, x0c:x1c][roi.astype(bool)].sum()) / n if n else 0.0


def min_area_rect(points: np.ndarray) -> np.ndarray:
    """The minimum-area rectangle (4, 2) around points (Freeman & Shapira)."""
    import cv2

    return cv2.boxPoints(cv2.minAreaRect(points.astype(np.float32))).astype(float)


def pair_rectangles(lines: np.ndarray, mask: np.ndarray, min_width_px: float,
                    max_width_px: float, min_length_px: float, min_coverage: float = 0.7,
                    angle_tol_deg: float = 4.0) -> list[np.ndarray]:
    """Group parallel lines by orientation and proximity; each pair bounds a rectangle.

    For every line and each side, the nearest parallel line within the width range whose
    overlap is long enough and whose band between them is mostly lumber gives one group; the
    group's clipped end points give a minimum-area rectangle.
    """
    n = len(lines)
    if n < 2:
        return []
    ang = _angle(lines)
    tol = np.radians(angle_tol_deg)
    rects: list[np.ndarray] = []
    seen: set[tuple[int, int]] = set()
    for i in range(n):
        d = np.array([np.cos(ang[i]), np.sin(ang[i])])
        nrm = np.array([-d[1], d[0]])
        p = lines[i, :2]
        ti = np.sort([0.0, float((lines[i, 2:] - p) @ d)])
        par = np.flatnonzero(_angle_diff(ang, ang[i]) <= tol)
        par = par[par != i]
        if par.size == 0:
            continue
        mids = (lines[par, :2] + lines[par, 2:]) / 2 - p
        off = mids @ nrm
        t1, t2 = (lines[par, :2] - p) @ d, (lines[par, 2:] - p) @ d
        lo = np.maximum(np.minimum(t1, t2), ti[0])
        hi = np.minimum(np.maximum(t1, t2), ti[1])
        ok = (np.abs(off) >= min_width_px) & (np.abs(off) <= max_width_px) & (hi - lo >= min_length_px)
        for side in (1, -1):
            cand = par[ok & (np.sign(off) == side)]
            if cand.size == 0:
                continue
            for j in cand[np.argsort(np.abs(off[np.searchsorted(par, cand)]))]:
                k = int(np.searchsorted(par, j))
                a, b = lo[k], hi[k]
                pts = np.array([p + a * d, p + b * d, p + a * d + off[k] * nrm,
                                p + b * d + off[k] * nrm])
                rect = min_area_rect(pts)
                if polygon_coverage(mask, rect) >= min_coverage:
                    key = (min(i, int(j)), max(i, int(j)))
                    if key not in seen:
                        seen.add(key)
                        rects.append(rect)
                    break
    return rects
