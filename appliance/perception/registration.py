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
cumulative sums); the shift along the member from the ends of the level cells in the band,
trusted only where the uncovered end shows the table. The window geometry and the
histogram of all window cells are cached per design and raster (fixed for a fixed camera).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from appliance.design.model import Design
from appliance.perception.geometry import DesignRaster
from appliance.perception.refinement import shape_of
from appliance.perception.surface import Surface

BIN_IN = 0.25
STRIDE = 2


@dataclass(frozen=True)
class Placement:
    """How one member lies relative to its footprint (design inches and degrees)."""

    component_id: str
    status: str  # on_footprint | misplaced | not_found | not_in_view
    coverage: float  # share of the best band at the member's top level
    design_coverage: float  # the same at the design pose
    offset_in: tuple[float, float]  # centre shift (design x, y)
    angle_deg: float  # turn about the footprint centre, counter-clockwise
    corners: np.ndarray  # (4, 2) the footprint as the member lies

    @property
    def moved(self) -> bool:
        """Whether it lies measurably off its design footprint."""
        return self.offset_in != (0.0, 0.0) or self.angle_deg != 0.0

    def as_evidence(self) -> dict:
        """Optional keys for a component's evidence (rectangles.json, state.json)."""
        return {"placement": self.status, "placement_coverage": round(self.coverage, 3),
                "offset_in": [round(self.offset_in[0], 2), round(self.offset_in[1], 2)],
                "angle_deg": round(self.angle_deg, 2)}


@dataclass
class Window:
    """One member's search window: ROI, claimed cells, strided cell coordinates."""

    component_id: str
    level: float  # metres
    center: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    half: float  # half length, in
    width: float
    corners: np.ndarray
    roi: tuple[int, int, int, int]  # r0, r1, c0, c1 (raster rows/cols)
    claimed: np.ndarray  # bool ROI: other members' footprints
    cells: np.ndarray  # flat raster indices of strided unclaimed ROI cells
    u: np.ndarray
    v: np.ndarray
    angles: np.ndarray  # trial turns, degrees
    vmax: float  # across-width reach of the histograms, in
    nbins: int
    all_hist: np.ndarray  # (angles, bins) counts of all strided unclaimed cells


@dataclass(frozen=True)
class Params:
    """Search range, tolerances and thresholds of the registration."""

    max_shift_in: float = 5.0
    max_turn_deg: float = 11.0
    max_end_turn_in: float = 12.0  # long members: search turns moving an end at most this
    turn_step_deg: float = 1.0
    along_search_in: float = 5.0
    end_margin_in: float = 0.75
    found: float = 0.5  # band coverage at which a member is found
    tol_offset_in: float = 1.25  # a crew's tolerance: beyond it the member is misplaced
    tol_angle_deg: float = 3.5
    misplaced_gain: float = 0.15  # the off pose must explain this much more than the design
    min_candidate: float = 0.5  # unclaimed share a candidate band needs
    table_gap: float = 0.7  # share of an uncovered end at table height to trust the gap
    table_in: float = 1.0  # below this height a cell shows the table
    min_end_gap_in: float = 2.0  # an uncovered end shorter than this is depth-edge loss


def _angles(p: Params, half: float) -> np.ndarray:
    """Trial turns for a member of this half length (degrees)."""
    limit = min(p.max_turn_deg, math.degrees(math.atan(p.max_end_turn_in / max(half, 1.0))))
    n = max(int(round(limit / p.turn_step_deg)), 1)
    return (np.arange(-n, n + 1) * p.turn_step_deg).astype(np.float32)


def _rotated(u: np.ndarray, v: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u', v') of cells in every trial frame: (cells, angles)."""
    t = np.radians(angles)[None, :]
    c, s = np.cos(t), np.sin(t)
    uu, vv = u[:, None], v[:, None]
    return uu * c + vv * s, -uu * s + vv * c


def _fill(raster: DesignRaster, corners: np.ndarray, roi: tuple[int, int, int, int]) -> np.ndarray:
    import cv2

    r0, r1, c0, c1 = roi
    m = np.zeros((r1 - r0, c1 - c0), np.uint8)
    px = raster.to_px(corners) - [c0, r0]
    cv2.fillPoly(m, [np.round(px * 16).astype(np.int32)], 1, shift=4)
    return m.astype(bool)


class Registration:
    """Per design and raster: the windows; per frame: :meth:`run`."""

    def __init__(self, design: Design, raster: DesignRaster, params: Params | None = None) -> None:
        self.p = params or Params()
        self.raster = raster
        comps = list(design.components)
        boxes = {c.component_id: tuple(round(v, 1) for v in c.geometry.bounding_box) for c in comps}
        self.windows = [self._window(c, comps, boxes) for c in comps]
        full = (0, raster.height, 0, raster.width)
        covered = np.zeros((raster.height, raster.width), bool)
        for c in comps:
            covered |= _fill(raster, np.asarray(c.geometry.corners, float), full)
        self.covered = covered.ravel()

    def _window(self, comp, comps, boxes) -> Window:
        p, r = self.p, self.raster
        corners = np.asarray(comp.geometry.corners, float)
        s = shape_of(corners)
        a = np.array([math.cos(math.radians(s.angle)), math.sin(math.radians(s.angle))])
        n = np.array([-a[1], a[0]])
        c = np.asarray(s.center, float)
        half = s.length / 2
        angles = _angles(p, half)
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
        for o in comps:
            if o is comp or boxes[o.component_id] == boxes[comp.component_id]:
                continue  # itself, or a stacked layer sharing its footprint
            ob = o.geometry.bounding_box
            bb = comp.geometry.bounding_box
            if ob[0] > bb[2] + lon or ob[2] < bb[0] - lon or ob[1] > bb[3] + lon or ob[3] < bb[1] - lon:
                continue
            claimed |= _fill(r, np.asarray(o.geometry.corners, float), roi)
        rows = np.arange(roi[0], roi[1], STRIDE)
        cols = np.arange(roi[2], roi[3], STRIDE)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        keep = ~claimed[rr - roi[0], cc - roi[2]]
        rr, cc = rr[keep], cc[keep]
        xs = r.x0 + (cc + 0.5) / r.px_per_inch
        ys = r.y1 - (rr + 0.5) / r.px_per_inch
        u = (xs - c[0]) * a[0] + (ys - c[1]) * a[1]
        v = (xs - c[0]) * n[0] + (ys - c[1]) * n[1]
        cells = (rr * r.width + cc).ravel()
        w = Window(comp.component_id, round(comp.geometry.z_range[1] * 0.0254, 5), c, a, n, half,
                   s.width, corners, roi, claimed, cells, u.astype(np.float32),
                   v.astype(np.float32), angles, vmax, int(math.ceil(2 * vmax / BIN_IN)),
                   np.zeros(0))
        w.all_hist = self._hist(w, np.ones(len(u), bool))
        return w

    def _hist(self, w: Window, sel: np.ndarray) -> np.ndarray:
        """(angles, bins) counts of the selected window cells within the member's length."""
        uu, vv = _rotated(w.u[sel], w.v[sel], w.angles)
        ok = (np.abs(uu) <= w.half - self.p.end_margin_in) & (np.abs(vv) < w.vmax)
        b = ((vv + w.vmax) * (1.0 / BIN_IN)).astype(np.int32)
        idx = (np.arange(len(w.angles), dtype=np.int32)[None, :] * w.nbins + b)[ok]
        return np.bincount(idx, minlength=len(w.angles) * w.nbins).reshape(
            len(w.angles), w.nbins).astype(np.float32)

    def _bands(self, hist: np.ndarray, nb: int) -> np.ndarray:
        """Sums over every band of ``nb`` bins: (angles, bins - nb + 1)."""
        cs = np.concatenate([np.zeros((hist.shape[0], 1), np.float32), np.cumsum(hist, axis=1)], axis=1)
        return cs[:, nb:] - cs[:, :-nb]

    def run(self, surf: Surface) -> dict[str, Placement]:
        """Every member's placement in this frame."""
        out = {}
        with np.errstate(invalid="ignore"):
            at_table = (surf.heights[0.0] <= np.float32(self.p.table_in * 0.0254)).ravel()
        inside = surf.inside.ravel()
        blocked = self.covered | ~inside  # where a board running on cannot be seen
        for w in self.windows:
            lv = min(surf.levels, key=lambda x: abs(x - w.level))
            level = surf.at[lv].ravel()
            out[w.component_id] = self._one(w, level[w.cells], level, at_table, blocked, inside)
        return out

    def _one(self, w: Window, at: np.ndarray, level: np.ndarray, at_table: np.ndarray,
             claimed: np.ndarray, inside: np.ndarray) -> Placement:
        p = self.p
        none = Placement(w.component_id, "not_found", 0.0, 0.0, (0.0, 0.0), 0.0, w.corners)
        if inside[w.cells[::16]].mean() < 0.5:
            return Placement(w.component_id, "not_in_view", 0.0, 0.0, (0.0, 0.0), 0.0, w.corners)
        if at.sum() < 4:
            return none
        nb = max(int(round(w.width / BIN_IN)), 1)
        hit = self._bands(self._hist(w, at), nb)
        tot = self._bands(w.all_hist, nb)
        expected = max(2 * (w.half - p.end_margin_in), 1.0) * w.width * (
            self.raster.px_per_inch / STRIDE) ** 2
        cov = np.where(tot >= p.min_candidate * expected, hit / np.maximum(tot, 1.0), 0.0)
        d = -w.vmax + (np.arange(cov.shape[1]) + nb / 2) * BIN_IN  # band centres
        a0 = int(np.argmin(np.abs(w.angles)))
        j0 = int(np.argmin(np.abs(d)))
        design_cov = float(cov[a0, max(j0 - 1, 0):j0 + 2].max())
        in_range = np.abs(d) <= p.max_shift_in
        score = cov - 0.004 * np.abs(d)[None, :] - 0.002 * np.abs(w.angles)[:, None]
        score[:, ~in_range] = -1.0
        ia, jd = np.unravel_index(int(np.argmax(score)), score.shape)
        best = float(cov[ia, jd])
        if best < p.found:
            return Placement(w.component_id, "not_found", best, design_cov, (0.0, 0.0), 0.0, w.corners)
        theta, shift = float(w.angles[ia]), float(d[jd])
        along = 0.0
        if abs(theta) <= p.tol_angle_deg:
            along = self._along(w, at, level, at_table, claimed, shift)
        t = math.radians(theta)
        a2 = math.cos(t) * w.axis + math.sin(t) * w.normal
        n2 = -math.sin(t) * w.axis + math.cos(t) * w.normal
        offset = along * a2 + shift * n2
        R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        corners = w.center + (w.corners - w.center) @ R.T + offset
        off = (float(offset[0]), float(offset[1]))
        far = abs(shift) > p.tol_offset_in or abs(theta) > p.tol_angle_deg
        if far and best < design_cov + p.misplaced_gain:
            far = False  # the design pose explains it about as well: not evidence of a move
        far = far or (along != 0.0 and math.hypot(*off) > p.tol_offset_in)  # an end seen empty
        status = "misplaced" if far else "on_footprint"
        if not far and math.hypot(*off) < 0.3 and abs(theta) < 0.3:
            corners, off, theta = w.corners, (0.0, 0.0), 0.0
        return Placement(w.component_id, status, best, design_cov, off, theta, corners)

    def _samples(self, w: Window, lo: float, hi: float, shift: float) -> np.ndarray:
        """Flat raster indices of points along the band centre (and +-0.35 width), lo..hi."""
        uu, vv = np.meshgrid(np.arange(lo, hi, 0.5), np.linspace(-0.35, 0.35, 3) * w.width + shift)
        pts = w.center + uu.reshape(-1, 1) * w.axis + vv.reshape(-1, 1) * w.normal
        px = np.round(self.raster.to_px(pts) - 0.5).astype(int)
        ok = (px[:, 0] >= 0) & (px[:, 0] < self.raster.width) & (px[:, 1] >= 0) & (
            px[:, 1] < self.raster.height)
        return px[ok, 1] * self.raster.width + px[ok, 0]

    def _along(self, w: Window, at: np.ndarray, level: np.ndarray, at_table: np.ndarray,
               claimed: np.ndarray, shift: float) -> float:
        """Shift along the member, measured on its unturned band: one end seen empty (the
        table) for at least ``min_end_gap_in`` and the other end running on (past the
        design end at its level, into another member, or out of view)."""
        u_at, v_at = w.u[at], w.v[at]
        u2 = u_at[np.abs(v_at - shift) <= w.width / 2]
        if u2.size < 8:
            return 0.0
        lo_obs, hi_obs = np.percentile(u2, [1.0, 99.0])
        g_lo, g_hi = lo_obs + w.half, w.half - hi_obs  # uncovered length at either end
        if g_lo >= g_hi:  # starts late: shifted forward; check an inch off both ends
            g, s, gap, run = g_lo, g_lo, (0.5 - w.half, lo_obs - 1.0), (w.half, w.half + g_lo)
        else:
            g, s, gap, run = g_hi, -g_hi, (hi_obs + 1.0, w.half - 0.5), (-w.half - g_hi, -w.half)
        if g < self.p.min_end_gap_in:
            return 0.0  # ends lose up to an inch or two to depth edges: not a measurable shift
        empty = self._samples(w, gap[0], gap[1], shift)
        if empty.size < 4 or at_table[empty].mean() < self.p.table_gap:
            return 0.0  # the uncovered end is not seen empty (occluded, no depth)
        on = self._samples(w, run[0] + 0.5, run[1] - 0.5, shift)
        if on.size >= 3 and (level[on] | claimed[on]).mean() < 0.5:
            return 0.0  # the other end does not run on: a short or partly hidden board
        return float(s)


_CACHE: dict[tuple, Registration] = {}


def registration(design: Design, raster: DesignRaster) -> Registration:
    """The design's registration windows on this raster (cached)."""
    key = (id(design), tuple(design.ids()), raster)
    hit = _CACHE.get(key)
    if hit is None:
        if len(_CACHE) > 4:
            _CACHE.clear()
        hit = _CACHE[key] = Registration(design, raster)
    return hit


def placed_pixels(reg: Registration, cid: str, corners: np.ndarray, erode_px: int = 1) -> np.ndarray:
    """Flat raster indices of a placed footprint minus other members' footprints."""
    import cv2

    w = next(x for x in reg.windows if x.component_id == cid)
    m = _fill(reg.raster, corners, w.roi).astype(np.uint8)
    if erode_px > 0:
        e = cv2.erode(m, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
        if e.sum() >= 0.3 * m.sum():
            m = e
    sel = m.astype(bool) & ~w.claimed
    if sel.sum() < 0.2 * m.sum():
        sel = m.astype(bool)
    rr, cc = np.nonzero(sel)
    return (rr + w.roi[0]) * reg.raster.width + cc + w.roi[2]
