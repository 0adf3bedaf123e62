"""A neighbour's board as it lies: the cells beside its mark its own lay explains.

A board seen on its footprint is not searched for a turn or a shift (it is there). Laid a
degree or two turned, or a little off, as a crew lays it, its top still shows a strip beside
its mark, outside every footprint. That strip can fill half of another member's band beside
it and make that member look clearly seen off its own (empty) mark. So when a member is found
misplaced, each neighbour found on its footprint is measured within a crew's lay (a couple
of degrees, half an inch), and the member is registered again with the cells that lay covers
left out, as other members' footprints are. Only a neighbour whose top is at the member's
level can explain its level cells, and its own mark is never given away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from appliance.perception.ends import Seen
from appliance.perception.placement import Placement, Registrar, Window
from appliance.perception.surface import Surface


@dataclass
class Frame:
    """What one member's registration saw in one frame."""

    surf: Surface
    lv: float  # the level, metres
    at: np.ndarray  # window cells at the level
    ends: Seen
    inside: np.ndarray
    side: float


def explained(reg: Registrar, out: dict[str, Placement],
              ctx: dict[str, Frame]) -> dict[str, Placement]:
    """Members found misplaced, registered again without their neighbours' boards as laid."""
    for cid, pl in list(out.items()):
        if pl.status != "misplaced":
            continue
        w = reg.by_id[cid]
        ex = np.zeros(len(w.cells), bool)
        for o in w.near:
            q, ow = out.get(o), reg.by_id[o]
            if q is not None and q.status == "on_footprint" and q.design_coverage >= \
                    reg.p.on_design and ow.level == w.level:
                ex |= covers(w, ow, *_lay(reg, ow, ctx[o]))
        ex &= (np.abs(w.u) > w.half) | (np.abs(w.v) > w.width / 2)  # never its own mark
        if ex.any():
            out[cid] = replace(reg.one(w, ctx[cid], ex), footprint_empty=pl.footprint_empty)
    return out


def _lay(reg: Registrar, w: Window, f: Frame) -> tuple[float, np.ndarray]:
    """A member seen on its footprint as it lies (turn, centre offset), within a crew's lay:
    the lay that explains most of the cells off other members' footprints (as its own
    search counts them), among those whose whole board is as much at its level as the
    design pose's. The second test counts other footprints' cells too, so a board lying
    beside it never pulls it over: a lay gains that board only as much as it loses of its
    own. The design pose wins ties."""
    p = reg.p
    r = reg.raster
    level = f.surf.at[f.lv]
    limit = min(p.lay_turn_deg, math.degrees(math.atan(p.lay_end_in / max(w.half, 1.0))))
    turns = np.linspace(-limit, limit, 2 * max(int(math.ceil(limit / 0.25)), 1) + 1)
    shifts = np.arange(-p.lay_shift_in, p.lay_shift_in + 1e-6, 0.25)
    uu, vv = np.meshgrid(np.arange(-w.half + 0.25, w.half, 0.5),
                         np.arange(-w.width / 2 + 0.125, w.width / 2, 0.25), indexing="ij")
    uu, vv = uu.ravel(), vv.ravel()
    t = np.radians(turns)[:, None, None]
    ca, sa = np.cos(t), np.sin(t)
    u2 = uu * ca - (vv + shifts[None, :, None]) * sa  # in the footprint's frame
    v2 = uu * sa + (vv + shifts[None, :, None]) * ca
    x = w.center[0] + u2 * w.axis[0] + v2 * w.normal[0]
    y = w.center[1] + u2 * w.axis[1] + v2 * w.normal[1]
    col = np.floor((x - r.x0) * r.px_per_inch).astype(np.int64)
    row = np.floor((r.y1 - y) * r.px_per_inch).astype(np.int64)
    rr, cc = np.clip(row, 0, r.height - 1), np.clip(col, 0, r.width - 1)
    hit = np.where((col >= 0) & (col < r.width) & (row >= 0) & (row < r.height),
                   level[rr, cc], False)
    r0, r1, c0, c1 = w.roi
    inroi = (row >= r0) & (row < r1) & (col >= c0) & (col < c1)
    free = ~np.where(inroi, w.claimed[np.clip(rr - r0, 0, r1 - r0 - 1),
                                      np.clip(cc - c0, 0, c1 - c0 - 1)], False)
    whole = hit.mean(axis=2)
    own = (hit & free).sum(axis=2) / np.maximum(free.sum(axis=2), p.seen_floor * uu.size)
    i0, j0 = len(turns) // 2, int(np.argmin(np.abs(shifts)))
    own = np.where(whole >= whole[i0, j0] - p.near_best_fine, own, -1.0)
    cost = np.abs(shifts)[None, :] / p.tol_offset_in + np.abs(turns)[:, None] / p.tol_angle_deg
    near = own >= float(own.max()) - p.near_best_fine
    ia, jd = np.unravel_index(int(np.argmin(np.where(near, cost, np.inf))), own.shape)
    theta = float(turns[ia])
    t0 = math.radians(theta)
    return theta, float(shifts[jd]) * (-math.sin(t0) * w.axis + math.cos(t0) * w.normal)


def covers(w: Window, o: Window, theta: float, offset: np.ndarray) -> np.ndarray:
    """Which of ``w``'s window cells member ``o``'s board covers, turned and offset so."""
    t = math.radians(theta)
    a = math.cos(t) * o.axis + math.sin(t) * o.normal
    n = -math.sin(t) * o.axis + math.cos(t) * o.normal
    c = o.center + offset
    x = w.center[0] + w.u * w.axis[0] + w.v * w.normal[0] - c[0]
    y = w.center[1] + w.u * w.axis[1] + w.v * w.normal[1] - c[1]
    return (np.abs(x * a[0] + y * a[1]) <= o.half) & (np.abs(x * n[0] + y * n[1]) <= o.width / 2)
