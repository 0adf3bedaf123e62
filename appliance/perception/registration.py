"""Members as a crew places them: find each member near its footprint, measure how it lies.

Before nailing, boards lie up to about half an inch and a degree or two off their design
footprints, lumber is a little off its nominal width and long studs bow. For every member
the cells at its own top level in a window around its footprint are searched for the pose
(turn about the footprint centre, sideways shift, shift along its length) whose band of the
member's width holds the most of them. Cells of other members' footprints are left out
(they are those members' evidence), so a board is never explained by its neighbour, and a
pose that lies mostly on another member's footprint is not a candidate at all.

The turn and the sideways shift come from one histogram per trial angle (every level cell
rotated into the trial frame, binned across the width; a band sum is a difference of
cumulative sums); the shift along the member from where its whole extent fits both its
ends (:mod:`appliance.perception.ends`). A member found misplaced is registered again
without the cells a neighbour seen on its footprint covers as it lies, a little turned or
off (:mod:`appliance.perception.lay`). The window geometry and the
histogram of all window cells are cached per design and raster (fixed for a fixed camera).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from appliance.design.model import Design
from appliance.perception.claims import crossing, entered, resolve
from appliance.perception.ends import Seen, along_fit
from appliance.perception.geometry import DesignRaster, fill_cells
from appliance.perception.lay import Frame, explained
from appliance.perception.placement import Params, Placement, Window
from appliance.perception.refinement import shape_of
from appliance.perception.settings import PlacementSettings
from appliance.perception.surface import Surface

BIN_IN = 0.25
STRIDE = 2  # the windows are sampled at one cell in STRIDE**2


def _angles(p: Params, half: float) -> tuple[np.ndarray, int]:
    """Trial turns for a member of this half length (degrees) and the coarse stride: whole
    degrees first, then steps that move an end by about a bin (long members turn finely)."""
    limit = min(p.max_turn_deg, math.degrees(math.atan(p.max_end_turn_in / max(half, 1.0))))
    k = max(1, int(round(p.turn_step_deg / max(math.degrees(BIN_IN / max(half, 1.0)), 0.1))))
    m = max(int(math.ceil(limit / p.turn_step_deg)), 1)
    return (np.arange(-m * k, m * k + 1) * (p.turn_step_deg / k)).astype(np.float32), k


def _rotated(u: np.ndarray, v: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u', v') of cells in every trial frame: (cells, angles)."""
    t = np.radians(angles)[None, :]
    c, s = np.cos(t), np.sin(t)
    uu, vv = u[:, None], v[:, None]
    return uu * c + vv * s, -uu * s + vv * c


def _fill(raster: DesignRaster, corners: np.ndarray, roi: tuple[int, int, int, int]) -> np.ndarray:

    r0, r1, c0, c1 = roi
    m = np.zeros((r1 - r0, c1 - c0), np.uint8)
    return fill_cells(m, raster.to_px(corners), (c0, r0)).astype(bool)


class Registration:
    """Per design and raster: the windows; per frame: :meth:`run`."""

    def __init__(self, design: Design, raster: DesignRaster, params: Params | None = None) -> None:
        self.p = params or Params()
        self.raster = raster
        comps = list(design.components)
        boxes = {c.component_id: tuple(round(v, 1) for v in c.geometry.bounding_box) for c in comps}
        self.windows = [self._window(c, comps, boxes) for c in comps]
        self.design_corners = {w.component_id: w.corners for w in self.windows}
        self.by_id = {w.component_id: w for w in self.windows}
        self.crossing = crossing(comps)

    def _window(self, comp, comps, boxes) -> Window:
        p, r = self.p, self.raster
        corners = np.asarray(comp.geometry.corners, float)
        s = shape_of(corners)
        a = np.array([math.cos(math.radians(s.angle)), math.sin(math.radians(s.angle))])
        n = np.array([-a[1], a[0]])
        c = np.asarray(s.center, float)
        half = s.length / 2
        angles, stride = _angles(p, half)
        vmax = p.max_shift_in + s.width
        lat = vmax + half * math.sin(math.radians(float(angles.max())))
        lon = half + p.along_search_in
        box = np.array([c + i * lon * a + j * lat * n for i in (-1, 1) for j in (-1, 1)])
        px = r.to_px(box)
        c0, r0 = np.maximum(np.floor(px.min(axis=0)).astype(int), 0)
        c1 = min(int(np.ceil(px[:, 0].max())) + 1, r.width)
        r1 = min(int(np.ceil(px[:, 1].max())) + 1, r.height)
        roi = (int(r0), int(max(r1, r0 + 1)), int(c0), int(max(c1, c0 + 1)))
        claimed = np.zeros((roi[1] - roi[0], roi[3] - roi[2]), bool)
        near = []
        for o in comps:
            if o is comp or boxes[o.component_id] == boxes[comp.component_id]:
                continue  # itself, or a stacked layer sharing its footprint
            ob = o.geometry.bounding_box
            bb = comp.geometry.bounding_box
            if ob[0] > bb[2] + lon or ob[2] < bb[0] - lon or ob[1] > bb[3] + lon or ob[3] < bb[1] - lon:
                continue
            claimed |= _fill(r, np.asarray(o.geometry.corners, float), roi)
            near.append(o.component_id)
        # One cell in STRIDE**2, on diagonals: every row and every column is sampled, so a
        # shift across an axis-aligned member is resolved to one cell, not STRIDE cells.
        rr, cc = np.meshgrid(np.arange(roi[0], roi[1]), np.arange(roi[2], roi[3]), indexing="ij")
        keep = ((rr - cc) % (STRIDE * STRIDE) == 0) & ~claimed[rr - roi[0], cc - roi[2]]
        rr, cc = rr[keep], cc[keep]
        xs = r.x0 + (cc + 0.5) / r.px_per_inch
        ys = r.y1 - (rr + 0.5) / r.px_per_inch
        u = (xs - c[0]) * a[0] + (ys - c[1]) * a[1]
        v = (xs - c[0]) * n[0] + (ys - c[1]) * n[1]
        cells = (rr * r.width + cc).ravel()
        w = Window(comp.component_id, round(comp.geometry.z_range[1] * 0.0254, 5), c, a, n, half,
                   s.width, corners, roi, claimed, cells, u.astype(np.float32),
                   v.astype(np.float32), angles, stride, vmax, int(math.ceil(2 * vmax / BIN_IN)),
                   np.zeros(0), np.zeros(0, bool))
        w.all_hist = np.zeros((len(angles), w.nbins), np.float32)
        w.own = (np.abs(w.u) <= half - p.end_margin_in) & (np.abs(w.v) <= max(s.width / 2 - 0.25, 0.25))
        w.done = np.zeros(len(angles), bool)
        w.near = near
        return w

    def _hist(self, w: Window, u: np.ndarray, v: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(rows, bins) counts of points (u, v) within the member's length, in the trial
        frames ``w.angles[rows]``."""
        uu, vv = _rotated(u, v, w.angles[rows])
        ok = (np.abs(uu) <= w.half - self.p.end_margin_in) & (np.abs(vv) < w.vmax)
        b = ((vv + w.vmax) * (1.0 / BIN_IN)).astype(np.int32)
        idx = (np.arange(len(rows), dtype=np.int32)[None, :] * w.nbins + b)[ok]
        return np.bincount(idx, minlength=len(rows) * w.nbins).reshape(
            len(rows), w.nbins).astype(np.float32)

    def _coverage(self, w: Window, at: tuple[np.ndarray, np.ndarray], rows: np.ndarray,
                  nb: int, ex: np.ndarray | None = None) -> np.ndarray:
        """Share of each candidate band (trial turn x sideways shift) at the member's level;
        0 where the band lies mostly on other members' footprints or out of the window.
        Window cells ``ex`` (a neighbour's board as it lies) count as claimed too."""
        hit = self._bands(self._hist(w, at[0], at[1], rows), nb)
        todo = rows[~w.done[rows]]
        if todo.size:  # the window's own histogram, per trial turn, computed once
            w.all_hist[todo] = self._hist(w, w.u, w.v, todo)
            w.done[todo] = True
        tot = self._bands(w.all_hist[rows], nb)
        if ex is not None and ex.any():
            tot = tot - self._bands(self._hist(w, w.u[ex], w.v[ex], rows), nb)
        expected = max(2 * (w.half - self.p.end_margin_in), 1.0) * w.width * (
            self.raster.px_per_inch / STRIDE) ** 2
        # Over other members' footprints a band is not seen: those cells count as missing
        # beyond a small share (else a band half on a neighbour hides its own frayed edge).
        seen = np.maximum(tot, self.p.seen_floor * expected)
        return np.where(tot >= self.p.min_candidate * expected, hit / np.maximum(seen, 1.0), 0.0)

    def _pick(self, w: Window, cov: np.ndarray, rows: np.ndarray, d: np.ndarray,
              near_best: float) -> tuple[int, int]:
        """Of the poses about as good as the best, the one nearest the design pose (depth
        noise moves the maximum by a bin or a step; the unmoved fit is the likelier one)."""
        p = self.p
        cov_in = np.where((np.abs(d) <= p.max_shift_in)[None, :], cov, -1.0)
        near = cov_in >= float(cov_in.max()) - near_best
        cost = (np.abs(d)[None, :] / p.tol_offset_in
                + np.abs(w.angles[rows])[:, None] / p.tol_angle_deg)
        ia, jd = np.unravel_index(int(np.argmin(np.where(near, cost, np.inf))), cov.shape)
        return int(ia), int(jd)

    def _far_end(self, row: np.ndarray, d: np.ndarray, jd: int, side: float,
                 nb: int) -> tuple[int, float]:
        """Of the sideways shifts about as good as the chosen one, within a side face's
        reach of it, the one whose band lies farthest from the camera (index, and its shift
        to within a bin): the level cells run on towards the camera down the member's side
        face, so a band of the member's width fits anywhere along that run; the far edge is
        where the top face really ends. The band one bin farther loses a whole bin's share
        (1 / nb) of its coverage when the board's far edge lies at the chosen band's, less
        when it lies part of a bin beyond."""
        if abs(side) < BIN_IN / 2:
            return jd, float(d[jd])
        ok = (row >= float(row[jd]) - self.p.near_best_side) & (np.abs(d) <= self.p.max_shift_in)
        step = 1 if side > 0 else -1
        reach = int(round(abs(side) / BIN_IN))
        out = jd
        for k in range(1, reach + 1):
            j = jd + step * k
            if j < 0 or j >= len(row) or not ok[j]:
                break
            out = j
        k = out + step
        if k < 0 or k >= len(row) or abs(float(d[k])) > self.p.max_shift_in or float(
                row[k]) >= float(row[out]) - self.p.near_best_side:
            return out, float(d[out])  # no edge seen one bin farther (the side face's reach ends)
        part = float(np.clip(1.0 - (float(row[out]) - float(row[k])) * nb / max(float(row[out]), 1e-6),
                             0.0, 1.0))
        return out, float(d[out]) + step * part * BIN_IN

    def _bands(self, hist: np.ndarray, nb: int) -> np.ndarray:
        """Sums over every band of ``nb`` bins: (angles, bins - nb + 1)."""
        cs = np.concatenate([np.zeros((hist.shape[0], 1), np.float32), np.cumsum(hist, axis=1)], axis=1)
        return cs[:, nb:] - cs[:, :-nb]

    def run(self, surf: Surface) -> dict[str, Placement]:
        """Every member's placement in this frame."""
        out = {}
        empty: dict[float, np.ndarray] = {}
        inside = surf.inside.ravel()
        ctx: dict[str, Frame] = {}
        for w in self.windows:
            lv = min(surf.levels, key=lambda x: abs(x - w.level))
            level = surf.at[lv].ravel()
            if lv not in empty:  # seen empty at the level: the ray through it goes on down
                with np.errstate(invalid="ignore"):
                    below = surf.heights[lv] < np.float32(lv - self.p.empty_drop_in * 0.0254)
                empty[lv] = below.ravel()
            at = level[w.cells]
            f = ctx[w.component_id] = Frame(surf, lv, at, Seen(
                self.raster, level, empty[lv], w.claimed, w.roi), inside, self._side(w, surf, lv))
            pl = self.one(w, f)
            own = empty[lv][w.cells[w.own]]
            out[w.component_id] = replace(pl, footprint_empty=float(own.mean()) if own.size else 0.0)
        return entered(self, resolve(self, explained(self, out, ctx), ctx))

    def one(self, w: Window, f: Frame, ex: np.ndarray | None = None) -> Placement:
        """One member's placement in this frame, window cells ``ex`` left out."""
        at = f.at if ex is None else f.at & ~ex
        return self._one(w, at, self._seen(w, f.surf, f.lv, at), f.ends, f.inside, f.side, ex)

    def _side(self, w: Window, surf: Surface, lv: float) -> float:
        """How far a side face turned to the camera widens the member's top at its level
        (in, signed: + when the camera is on the member's -v side, so the top face lies at
        the +v end of what is seen). Only the face turned away from the camera is an edge
        of the top face itself."""
        if surf.eye_in is None:
            return 0.0
        ex, ey, ez = surf.eye_in
        lv_in = lv / 0.0254
        rv = ((w.center[0] - ex) * w.normal[0] + (w.center[1] - ey) * w.normal[1]) / max(
            ez - lv_in, 1.0)
        return float(self.p.side_drop_in * rv)

    def _seen(self, w: Window, surf: Surface, lv: float,
              at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the level cells' surface points really lie (u, v): a cell at level L whose
        height h is a little below L sees, along its ray, a point (L - h) * ray slope beyond
        it (a member's side face turned to the camera, seen obliquely off the image centre,
        passes the level test for half an inch or more beside the member; moved to where it
        stands, it piles up on the member's edge instead of widening its top face)."""
        u, v = w.u[at], w.v[at]
        if surf.eye_in is None:
            return u, v
        key = (round(surf.eye_in[0], 1), round(surf.eye_in[1], 1), round(surf.eye_in[2], 1), lv)
        slope = w.slopes.get(key)
        if slope is None:
            ex, ey, ez = surf.eye_in
            lv_in = lv / 0.0254
            x = w.center[0] + w.u * w.axis[0] + w.v * w.normal[0]
            y = w.center[1] + w.u * w.axis[1] + w.v * w.normal[1]
            k = 1.0 / max(ez - lv_in, 1.0)
            sx, sy = (x - ex) * k, (y - ey) * k
            slope = ((sx * w.axis[0] + sy * w.axis[1]).astype(np.float32),
                     (sx * w.normal[0] + sy * w.normal[1]).astype(np.float32))
            if len(w.slopes) > 4:
                w.slopes.clear()
            w.slopes[key] = slope
        dz = (np.float32(lv) - surf.heights[lv].ravel()[w.cells[at]]) * np.float32(1 / 0.0254)
        return u + dz * slope[0][at], v + dz * slope[1][at]

    def _one(self, w: Window, at: np.ndarray, seen: tuple[np.ndarray, np.ndarray],
             ends: Seen, inside: np.ndarray, side: float = 0.0,
             ex: np.ndarray | None = None) -> Placement:
        p = self.p
        none = Placement(w.component_id, "not_found", 0.0, 0.0, (0.0, 0.0), 0.0, w.corners)
        if inside[w.cells[::16]].mean() < 0.5:
            return Placement(w.component_id, "not_in_view", 0.0, 0.0, (0.0, 0.0), 0.0, w.corners)
        expected = max(2 * (w.half - p.end_margin_in), 1.0) * w.width * (
            self.raster.px_per_inch / STRIDE) ** 2
        if at.sum() < p.found * p.seen_floor * expected:
            return none  # too few level cells in the whole window for any band to be found
        nb = max(int(round(w.width / BIN_IN)), 1)
        d = -w.vmax + (np.arange(w.nbins - nb + 1) + nb / 2) * BIN_IN  # band centres
        j0 = int(np.argmin(np.abs(d)))
        zero = np.array([int(np.argmin(np.abs(w.angles)))])
        cov0 = self._coverage(w, seen, zero, nb, ex)
        design_cov = float(cov0[0, max(j0 - 1, 0):j0 + 2].max())
        if design_cov >= p.on_design:  # lies on its footprint: no turn or shift can be misplaced
            # but it may lie to the far side of its band (the side face fills the rest):
            # its ends are read where it lies
            _, shift = self._far_end(cov0[0], d, j0, side, nb)
            along = self._along(w, ends, 0.0, shift)
            return self.placed(w, design_cov, design_cov, 0.0, shift if along else 0.0, along)
        coarse = np.arange(0, len(w.angles), w.stride)
        cov_c = self._coverage(w, seen, coarse, nb, ex)
        ic, _ = self._pick(w, cov_c, coarse, d, p.near_best)
        centre = int(coarse[ic])
        fine = np.arange(max(centre - w.stride + 1, 0), min(centre + w.stride, len(w.angles)))
        cov = self._coverage(w, seen, fine, nb, ex)
        ia, jd = self._pick(w, cov, fine, d, p.near_best_fine)
        jd, shift = self._far_end(cov[ia], d, jd, side, nb)
        theta = float(w.angles[fine[ia]])
        best = float(cov[ia, jd])
        if best < p.found:
            return Placement(w.component_id, "not_found", best, design_cov, (0.0, 0.0), 0.0, w.corners)
        if (abs(shift) > p.tol_offset_in or abs(theta) > p.tol_angle_deg) and not self._far(
                w, best, design_cov, theta, shift):
            # its own footprint is seen at its level: the board beyond the tolerance is a
            # neighbour's (or another's lying off); this one is measured within tolerance
            rows = np.nonzero(np.abs(w.angles) <= p.tol_angle_deg)[0]
            cov = np.where((np.abs(d) <= p.tol_offset_in)[None, :],
                           self._coverage(w, seen, rows, nb, ex), 0.0)
            ia, jd = self._pick(w, cov, rows, d, p.near_best_fine)
            theta, best, shift = float(w.angles[rows[ia]]), float(cov[ia, jd]), float(d[jd])
        along = 0.0
        if abs(theta) <= p.tol_angle_deg:
            along = self._along(w, ends, theta, shift)
        return self.placed(w, best, design_cov, theta, shift, along)

    def _along(self, w: Window, ends: Seen, theta: float, shift: float) -> float:
        """The shift along the member where its whole extent fits its ends clearly better
        than on its footprint (:mod:`appliance.perception.ends`), else 0. Never towards an
        end that abuts another member's footprint where the board lies across (a block
        between studs, a stud between plates): it cannot slide into an installed one, and a
        board in an empty neighbour's slot is that neighbour."""
        p = self.p
        s, gain, left = along_fit(ends, w.center, w.axis, w.normal, w.half, w.width, theta,
                                  shift, p.along_search_in, BIN_IN)
        clear = gain >= p.along_evidence_in and left >= p.along_left * abs(s)
        if not (abs(s) >= p.min_along_in and clear) or self._abuts(w, shift, 1 if s > 0 else -1):
            return 0.0
        return s

    def _abuts(self, w: Window, shift: float, end: int) -> bool:
        """Whether the member's ``end`` (+1 / -1 along its axis), at ``shift`` across, touches
        another member's footprint."""
        import cv2

        tip = w.center + shift * w.normal + end * (w.half + 0.4) * w.axis
        pts = [tip + f * w.width * w.normal for f in (-0.25, 0.0, 0.25)]
        for cid in w.near:
            poly = self.design_corners[cid].astype(np.float32)
            if any(cv2.pointPolygonTest(poly, (float(q[0]), float(q[1])), False) >= 0
                   for q in pts):
                return True
        return False

    def _far(self, w: Window, best: float, design_cov: float, theta: float,
             shift: float) -> bool:
        """Beyond a crew's tolerance. Moved sideways: only if its own footprint is left
        about as empty as a board moved by the tolerance leaves it (a board seen on its
        footprint is there, whatever lies beside it). Turned: only if the turned pose
        explains clearly more. Either only for a board clearly seen where it lies (a board
        barely found, at the image border or half hidden, is not called misplaced). A turn
        counts only when it moves the member's ends beyond the offset tolerance too: a short
        member's (a cripple, a block) turn is not measurable to a few degrees, and a block
        turned so little that its ends stay within the tolerance is where it belongs."""
        p = self.p
        if best < p.misplaced_seen:
            return False
        left = max(p.found, 1.0 - p.tol_offset_in / max(w.width, 1e-6)) + 0.05
        turned = abs(theta) > p.tol_angle_deg and (
            w.half * math.sin(math.radians(abs(theta))) > p.tol_offset_in)
        return (abs(shift) > p.tol_offset_in and design_cov <= left) or (
            turned and best >= design_cov + p.misplaced_gain)

    def placed(self, w: Window, best: float, design_cov: float, theta: float, shift: float,
                along: float) -> Placement:
        """The member as found: turned ``theta``, shifted ``shift`` across and ``along``."""
        p = self.p
        t = math.radians(theta)
        a2 = math.cos(t) * w.axis + math.sin(t) * w.normal
        n2 = -math.sin(t) * w.axis + math.cos(t) * w.normal
        offset = along * a2 + shift * n2
        R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        corners = w.center + (w.corners - w.center) @ R.T + offset
        off = (float(offset[0]), float(offset[1]))
        far = self._far(w, best, design_cov, theta, shift) or (along != 0.0 and math.hypot(*off) > p.tol_offset_in)  # an end seen empty
        status = "misplaced" if far else "on_footprint"
        if not far and math.hypot(*off) < 0.2 and math.radians(abs(theta)) * w.half < 0.2:
            corners, off, theta = w.corners, (0.0, 0.0), 0.0
        return Placement(w.component_id, status, best, design_cov, off, theta, corners)


_CACHE: dict[tuple, Registration] = {}


def params_for(site: PlacementSettings | None) -> Params:
    """The registration's parameters with a site's placement tolerance and search range."""
    if site is None:
        return Params()
    return replace(Params(), tol_offset_in=site.misplaced_offset_in,
                   tol_angle_deg=site.misplaced_angle_deg, max_shift_in=site.search_shift_in,
                   max_turn_deg=site.search_turn_deg)


def registration(design: Design, raster: DesignRaster,
                 site: PlacementSettings | None = None) -> Registration:
    """The design's registration windows on this raster with a site's tolerances (cached)."""
    params = params_for(site)
    key = (id(design), tuple(design.ids()), raster, params)
    hit = _CACHE.get(key)
    if hit is None:
        if len(_CACHE) > 4:
            _CACHE.clear()
        hit = _CACHE[key] = Registration(design, raster, params)
    return hit


def placed_pixels(reg: Registration, cid: str, corners: np.ndarray, erode_px: int = 1) -> np.ndarray:
    """Flat raster indices of a placed footprint minus other members' footprints."""
    import cv2

    w = reg.by_id[cid]
    px = reg.raster.to_px(corners)
    r0 = max(int(np.floor(px[:, 1].min())) - 1, w.roi[0])
    r1 = min(int(np.ceil(px[:, 1].max())) + 2, w.roi[1])
    c0 = max(int(np.floor(px[:, 0].min())) - 1, w.roi[2])
    c1 = min(int(np.ceil(px[:, 0].max())) + 2, w.roi[3])
    if r1 <= r0 or c1 <= c0:
        return np.zeros(0, np.int64)
    m: np.ndarray = _fill(reg.raster, corners, (r0, r1, c0, c1)).astype(np.uint8)
    if erode_px > 0:
        e = cv2.erode(m, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
        if e.sum() >= 0.3 * m.sum():
            m = e
    sel = m.astype(bool) & ~w.claimed[r0 - w.roi[0]:r1 - w.roi[0], c0 - w.roi[2]:c1 - w.roi[2]]
    if sel.sum() < 0.2 * m.sum():
        sel = m.astype(bool)
    rr, cc = np.nonzero(sel)
    return (rr + r0) * reg.raster.width + cc + c0
