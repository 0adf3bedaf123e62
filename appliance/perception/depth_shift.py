"""Depth-to-colour misregistration: the whole-pixel shift of the depth image, from the boards.

A RealSense's depth is registered to its colour image to within a pixel or two, and the
pose comes from the colour image (the markers). The shift is one of camera pixels, found
on the design's top-level members and applied to the height image before it is resampled.

Only the edges of faces turned away from the camera are used (a member left of the
camera's nadir: its left edge), because a side face turned to the camera passes the level
test for half an inch or more beside the member and moves its near edge; an edge against
another top-level member's footprint is left out too (no step in depth there). Boards lie
up to half an inch off their footprints before nailing, so one board's displacement is not
the camera's shift: each seen board gives its own (the median along its far edge), and an
axis takes the median over at least ``MIN_VOTES`` boards, else no shift (two plates cannot
tell a misregistered camera from two boards a crew laid a little low). Every board counts
once whatever its length, and a board lying inches off has its edges beyond the reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.perception.geometry import INCH, DesignRaster, PoseCache, centres_inside, project

REACH_CELLS = 4
MIN_VOTES = 4
MIN_EDGE = 6  # far-edge cells a board needs on an axis to vote there
SEEN = 0.5  # share of its far edge a board must show to vote


@dataclass(frozen=True)
class EdgeModel:
    """The far edges of the top-level members, per member, and the pixel Jacobian."""

    rows: np.ndarray  # (N,) raster row of each edge (diff index)
    cols: np.ndarray  # (N,) raster column
    axis: np.ndarray  # (N,) 1: between columns c and c+1, 0: between rows r and r+1
    sign: np.ndarray  # (N,) +1 a member starts, -1 it ends (along increasing index)
    member: np.ndarray  # (N,) index of the member the edge belongs to
    members: int
    px_per_cell: np.ndarray  # (2, 2) camera pixels (x, y) per raster (col, row) at the centre


_MODELS = PoseCache(8)


def _fill(raster: DesignRaster, corners: np.ndarray) -> tuple[np.ndarray, int, int]:

    px = raster.to_px(corners)
    c0, r0 = np.floor(px.min(axis=0)).astype(int) - 2
    c1, r1 = np.ceil(px.max(axis=0)).astype(int) + 3
    m = centres_inside((int(r1 - r0), int(c1 - c0)), px, (c0, r0))
    return m.astype(np.int8), int(r0), int(c0)


def _stamp(cover: np.ndarray, m: np.ndarray, r0: int, c0: int) -> None:
    """Add a member's local mask into the raster-wide cover count (clipped to the raster)."""
    h, w = cover.shape
    rs, cs = max(r0, 0), max(c0, 0)
    re, ce = min(r0 + m.shape[0], h), min(c0 + m.shape[1], w)
    if rs < re and cs < ce:
        cover[rs:re, cs:ce] += m[rs - r0:re - r0, cs - c0:ce - c0]


def edge_model(footprints: list[np.ndarray], raster: DesignRaster, K: np.ndarray,
               T: np.ndarray, top_m: float, eye_in: tuple[float, float, float]) -> EdgeModel:
    """The far-edge model of the top-level footprints (design inches) for this pose
    (cached: a cell's camera is fixed)."""
    key = (raster, round(top_m, 6), tuple(np.asarray(f, float).round(3).tobytes()
                                          for f in footprints))
    hit = _MODELS.get(key, K, T)
    if hit is not None:
        return hit  # type: ignore[return-value]
    eye_col, eye_row = raster.to_px(np.array([eye_in[:2]]))[0]
    fills = [_fill(raster, np.asarray(corners, float)) for corners in footprints]
    cover = np.zeros((raster.height + 1, raster.width + 1), np.int16)
    for m, r0, c0 in fills:
        _stamp(cover, m, r0, c0)
    parts = []
    for k, (m, r0, c0) in enumerate(fills):
        for axis, eye in ((1, eye_col), (0, eye_row)):
            d = np.diff(m, axis=axis)
            r, c = np.nonzero(d)
            s = d[r, c].astype(np.float32)
            r, c = r + r0, c + c0
            idx = (c if axis == 1 else r) + 0.5
            # a rising edge is a face towards lower index: hidden from a camera beyond it
            keep = np.where(s > 0, idx < eye, idx > eye)
            ok = keep & (r >= 0) & (c >= 0) & (r < raster.height - 1) & (c < raster.width - 1)
            out_r = np.clip(np.where((s < 0) & (axis == 0), r + 1, r), 0, raster.height)
            out_c = np.clip(np.where((s < 0) & (axis == 1), c + 1, c), 0, raster.width)
            ok &= cover[out_r, out_c] == 0  # the cell beyond is another member's top: no step
            parts.append((r[ok], c[ok], np.full(int(ok.sum()), axis, np.int8), s[ok],
                          np.full(int(ok.sum()), k, np.int32)))
    rows, cols, axes, signs, member = (np.concatenate(p) for p in zip(*parts, strict=True))
    x0, y0, x1, y1 = (raster.x0, raster.y1 - raster.height / raster.px_per_inch,
                      raster.x0 + raster.width / raster.px_per_inch, raster.y1)
    centre = np.array([[(x0 + x1) / 2, (y0 + y1) / 2, top_m / INCH]])
    step = 1.0 / raster.px_per_inch
    base = project(centre * INCH, K, T)[0]
    dcol = project((centre + [step, 0, 0]) * INCH, K, T)[0] - base
    drow = project((centre - [0, step, 0]) * INCH, K, T)[0] - base
    model = EdgeModel(rows.astype(np.int32), cols.astype(np.int32), axes, signs, member,
                      len(footprints), np.stack([dcol, drow], axis=1))
    _MODELS.put(key, K, T, model)
    return model


def _member_shifts(obs: np.ndarray, model: EdgeModel, axis: int,
                   reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Each seen board's own displacement (cells) on one raster axis: the median of the
    displacements at which its far-edge cells meet an observed edge. A board is counted
    when at least ``SEEN`` of its far edge is met within the reach, and a board turned a
    little still counts at its centre (the median of its spread)."""
    sel = model.axis == axis
    r, c, s, m = model.rows[sel], model.cols[sel], model.sign[sel], model.member[sel]
    if r.size == 0:
        return np.zeros(0), np.zeros(0)
    ks = np.arange(-reach, reach + 1)
    score = np.zeros((len(ks), model.members), np.float32)
    for i, k in enumerate(ks):
        rr = np.clip(r + (k if axis == 0 else 0), 0, obs.shape[0] - 1)
        cc = np.clip(c + (k if axis == 1 else 0), 0, obs.shape[1] - 1)
        score[i] = np.bincount(m, weights=s * obs[rr, cc], minlength=model.members)
    edges = np.bincount(m, minlength=model.members)
    side = np.sign(np.bincount(m, weights=s, minlength=model.members))
    hits = np.clip(score, 0, None)
    total = hits.sum(axis=0)
    ok = (edges >= MIN_EDGE) & (total >= SEEN * edges)
    if not ok.any():
        return np.zeros(0), np.zeros(0)
    cum = np.cumsum(hits[:, ok], axis=0) / total[ok]
    below = (cum < 0.5).sum(axis=0)  # first trial displacement reaching half the hits
    prev = np.where(below > 0, cum[np.maximum(below - 1, 0), np.arange(cum.shape[1])], 0.0)
    here = cum[below, np.arange(cum.shape[1])]
    frac = (0.5 - prev) / np.maximum(here - prev, 1e-6)  # within that cell
    return ks[below] - 0.5 + frac, side[ok]


def _axis_shift(obs: np.ndarray, model: EdgeModel, axis: int, reach: int) -> float:
    """The displacement (cells) on one raster axis common to the seen boards, or 0 when
    fewer than MIN_VOTES boards are seen. Depth edges read a little inside a board on
    both sides (smoothing, flying pixels), so the boards whose far edge is a start and
    those whose far edge is an end are taken apart and their medians averaged: the
    erosion cancels. With one side only, the median of all."""
    votes, side = _member_shifts(obs, model, axis, reach)
    if votes.size < MIN_VOTES:
        return 0.0
    starts, ends = votes[side > 0], votes[side < 0]
    if min(starts.size, ends.size) >= 2:
        return 0.5 * float(np.median(starts) + np.median(ends))
    return float(np.median(votes))


def depth_shift(at_top: np.ndarray, model: EdgeModel,
                reach: int = REACH_CELLS) -> tuple[int, int]:
    """The camera-pixel shift (dx, dy) of the depth image: on each raster axis the
    displacement common to the seen boards' far edges (none where fewer than MIN_VOTES
    boards are seen), converted to camera pixels at the raster centre."""
    if model.rows.size < 50 or at_top.sum() < 50:
        return 0, 0
    a = at_top.astype(np.int8)
    shift = [_axis_shift(np.diff(a, axis=axis).astype(np.float32), model, axis, reach)
             for axis in (1, 0)]
    px = model.px_per_cell @ np.array(shift)
    return int(np.rint(px[0])), int(np.rint(px[1]))


def top_footprints(design, top_m: float) -> list[np.ndarray]:  # noqa: ANN001
    """The design footprints (inches) of the members whose top is at ``top_m``."""
    return [np.asarray(c.geometry.corners, float) for c in design.components
            if abs(c.geometry.z_range[1] * INCH - top_m) < 1e-4]
