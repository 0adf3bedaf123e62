"""Raw-depth evidence the geometric agent measures itself: the height profile across a member.

A narrow empty slot between installed boards cannot be told from a board by the share of
its pixels at the top height: looking down at an angle, the camera sees the neighbour's
side face through the slot, and depth smoothing fills the rest. Across the slot's width,
though, the height then ramps from the neighbour's top down towards the table, while an
installed member is flat at its top. Each position across the width is the median over the
member's whole length, which averages the depth noise away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.agents.geometric.geometry import heights_at
from appliance.camera.frame import Frame
from appliance.design.model import Component, Design
from appliance.perception.model import ComponentEvidence

ACROSS = 7
ALONG = 40
INSET = 0.1
SMALL_LENGTH_IN = 3.0  # shorter members: core samples instead of shares and profiles


@dataclass(frozen=True)
class WidthProfile:
    """Median height (inches) at ACROSS positions across a member's width."""

    heights: tuple[float, ...]
    top: float
    valid: bool
    at_mark: WidthProfile | None = None  # a board measured off its mark: the profile on it

    def flat_share(self, tolerance: float = 1.0) -> float:
        """Share of positions across the width at the member's top height."""
        h = np.asarray(self.heights)
        ok = np.isfinite(h)
        return float((np.abs(h[ok] - self.top) <= tolerance).mean()) if ok.any() else 0.0

    def sunken(self, drop_in: float = 1.0, table_in: float = 1.0) -> bool:
        """True when the surface across the width lies well below the top (an empty place),
        where the board was measured and, for a board measured within the tolerance off its
        mark, on its mark too: a sub-inch misreading of the lay (a turned group beside an
        opening) must not turn a board that is there into an empty place."""
        if self.at_mark is not None and not self.at_mark.sunken(drop_in, table_in):
            return False
        return self._sunken(drop_in, table_in)

    def _sunken(self, drop_in: float, table_in: float) -> bool:
        """:meth:`sunken` on this profile alone.

        Most of the width low (4 of 7 positions) is an empty place. Three low positions
        count only as a ramp of intermediate heights (a neighbour's side face seen through
        an empty slot): depth edges and a pixel or two of depth-to-colour misalignment
        at an installed member's edge drop two or three positions to the table instead, and
        noisy depth (a D435 at 3.8 m) drops a position on each edge: three low positions
        split between the two edges are not an empty place.
        """
        if not self.valid:
            return False
        h = np.asarray(self.heights)
        where = np.nonzero(np.isfinite(h) & (h < self.top - drop_in))[0]
        low = h[where]
        if self.step(drop_in):
            return False  # a board a little off sideways: its strip beside it shows the table
        if len(low) >= 4:
            return True
        if self.ramp(drop_in):
            return True
        if len(low) == 3 and bool((low > table_in).all()) and int(where[-1] - where[0]) == 2:
            return True  # side by side: a slope seen through a slot, not two depth edges
        return False

    def step(self, drop_in: float = 1.0, table_in: float = 2.0, min_top: int = 3,
             edge_in: float = 2.5, flat_in: float = 0.7) -> bool:
        """True when the profile is a step: ``min_top`` or more positions within ``drop_in``
        of the top in a run from one edge, then a sharp fall (``edge_in`` between two
        adjacent positions) to the table seen at the other edge: a board laid a fraction of
        an inch sideways of its footprint, not an empty place. A neighbour's side face seen
        through a slot falls steadily across it instead, without such an edge."""
        h = np.asarray(self.heights)
        if not np.isfinite(h).all():
            return False
        for seq in (h, h[::-1]):
            high = np.abs(seq - self.top) <= drop_in
            k = len(seq) if high.all() else int(np.argmin(high))
            if k < min_top or k == len(seq) or high[k:].any():
                continue
            falls = -np.diff(seq[k - 1:])
            if falls.max() >= edge_in and seq[-1] < table_in and (falls >= -0.5).all():
                return True
            # four flat at the top from one edge: no side face seen through a slot stays
            # within flat_in of the top over 0.7 in of it (that needs a view 45 deg off vertical)
            flat = np.abs(seq - self.top) <= flat_in
            if bool(flat[:4].all()) and bool((seq[4:] < self.top - drop_in).all()):
                return True
        return False

    def ramp(self, drop_in: float = 1.0, mid_in: float = 0.5, noise_in: float = 0.25) -> bool:
        """True when the height falls steadily across the width (a side face, seen at an
        angle through an empty slot between installed neighbours): monotone within
        ``noise_in``, the middle below the top by ``mid_in``, the inner positions alone
        falling by ``0.9 * drop_in`` and the whole width by ``1.5 * drop_in``. An installed
        member is flat; a misaligned depth edge drops only the outermost position.
        """
        h = np.asarray(self.heights)
        if not np.isfinite(h).all() or h.max() > self.top + mid_in:
            return False
        sign = np.sign(h[-1] - h[0])
        inner = h[1:-1]
        return bool((sign * np.diff(h) >= -noise_in).all()
                    and h[len(h) // 2] < self.top - mid_in
                    and abs(inner[-1] - inner[0]) >= 0.9 * drop_in
                    and abs(h[-1] - h[0]) >= 1.5 * drop_in)


def placed_corners(evidence: list[ComponentEvidence]) -> dict[str, np.ndarray]:
    """Members perception found a little off their footprints (within tolerance): where
    they lie. Their raw-depth samples are taken there, not on the design footprint."""
    out = {}
    for e in evidence:
        corners = getattr(e, "placed_corners", None)
        if corners is not None and getattr(e, "placement", None) == "on_footprint":
            out[e.component_id] = np.asarray(corners, dtype=float)
    return out


def registered(ev: ComponentEvidence | None, coverage: float = 0.7, at_top: float = 0.8) -> bool:
    """Whether perception found the board where it lies (a little off its footprint) with
    its top face seen on most of it: direct evidence that outweighs the width profile,
    which a sub-inch shift (crew placement, calibration, depth registration) turns into a
    ramp across a narrow member."""
    return (ev is not None and getattr(ev, "placement", None) == "on_footprint"
            and float(getattr(ev, "placement_coverage", 0.0)) >= coverage
            and ev.at_top >= at_top)


def _corners(c: Component, placed: dict[str, np.ndarray] | None) -> np.ndarray:
    if placed and c.component_id in placed:
        return placed[c.component_id]
    return np.asarray(c.geometry.corners, dtype=float)


def _grid(c: Component, placed: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """(ACROSS * ALONG, 2) points on a footprint, rows across the width."""
    cr = _corners(c, placed)
    a, b, d = cr[0], cr[1], cr[3]
    if np.hypot(*(b - a)) < np.hypot(*(d - a)):
        b, d = d, b
    s = (np.arange(ALONG) + 0.5) / ALONG
    t = INSET + (1 - 2 * INSET) * np.arange(ACROSS) / (ACROSS - 1)
    ss, tt = np.meshgrid(s, t)
    return a + ss.reshape(-1, 1) * (b - a) + tt.reshape(-1, 1) * (d - a)


def width_profiles(frame: Frame, design: Design, occluder_in: float = 2.5,
                   min_valid: float = 0.3,
                   placed: dict[str, np.ndarray] | None = None) -> dict[str, WidthProfile]:
    """Every member's width profile from the raw depth (cached on the frame)."""
    key = ("fw_width_profiles", design.frame_id, tuple(design.ids()),
           tuple(sorted((k, v.tobytes()) for k, v in (placed or {}).items())))
    cached = frame.meta.get("fw_width_profiles")
    if cached is not None and cached[0] == key:
        return cached[1]  # type: ignore[no-any-return]
    moved = [c for c in design.components if placed and c.component_id in placed]
    comps = design.components + moved  # the moved ones once more, on their marks
    pts = np.concatenate([_grid(c, placed) for c in design.components] + [_grid(c) for c in moved])
    tops = np.repeat([float(c.geometry.z_range[1]) for c in comps], ACROSS * ALONG)
    h = heights_at(frame, pts, tops).reshape(len(comps), ACROSS, ALONG)
    top_c = np.array([float(c.geometry.z_range[1]) for c in comps])[:, None, None]
    h = np.where(h > top_c + occluder_in, np.nan, h)  # a person, an arm, a held board
    finite = np.isfinite(h)
    valid = finite.mean(axis=(1, 2)) >= min_valid
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows stay NaN
            prof = np.nanmedian(h, axis=2)  # (components, ACROSS)
    out: dict[str, WidthProfile] = {}
    marks = {c.component_id: len(design.components) + k for k, c in enumerate(moved)}
    for i, c in enumerate(design.components):
        small = c.geometry.length < SMALL_LENGTH_IN  # its "width" straddles its neighbours
        j = marks.get(c.component_id)
        mark = None if j is None else WidthProfile(tuple(float(v) for v in prof[j]),
                                                   float(top_c[j, 0, 0]), bool(valid[j]))
        out[c.component_id] = WidthProfile(tuple(float(v) for v in prof[i]),
                                           float(top_c[i, 0, 0]), bool(valid[i]) and not small,
                                           mark)
    frame.meta["fw_width_profiles"] = (key, out)
    return out


@dataclass(frozen=True)
class CoreHeights:
    """Raw-depth heights sampled in the inner part of a member's footprint."""

    at_top: float  # share of valid samples at the member's top height
    valid: float  # share of samples with depth (occluders excluded)


def core_heights(frame: Frame, design: Design, tolerance: float = 1.0,
                 occluder_in: float = 2.5, grid: int = 5,
                 placed: dict[str, np.ndarray] | None = None) -> dict[str, CoreHeights]:
    """Every member's core (inner 60 % of its footprint) at its top height, from raw depth.

    For members too small for pixel shares (a 0.9 in cripple is a handful of pixels) the
    median of a few raw samples in the middle still tells a top face from the table.
    """
    t = np.linspace(0.2, 0.8, grid)
    ss, tt = (m.reshape(-1, 1) for m in np.meshgrid(t, t))
    pts, tops = [], []
    for c in design.components:
        cr = _corners(c, placed)
        a, b, d = cr[0], cr[1], cr[3]
        pts.append(a + ss * (b - a) + tt * (d - a))
        tops.append(float(c.geometry.z_range[1]))
    top_arr = np.repeat(tops, grid * grid)
    h = heights_at(frame, np.concatenate(pts), top_arr).reshape(len(tops), grid * grid)
    top_c = np.asarray(tops)[:, None]
    h = np.where(h > top_c + occluder_in, np.nan, h)
    ok = np.isfinite(h)
    at_top = (np.abs(np.where(ok, h, -99.0) - top_c) <= tolerance).sum(axis=1)
    n = ok.sum(axis=1)
    return {c.component_id: CoreHeights(float(at_top[i] / n[i]) if n[i] else 0.0,
                                        float(n[i] / (grid * grid)))
            for i, c in enumerate(design.components)}


def small_member_evidence(frame: Frame, design: Design, evidence: list[ComponentEvidence],
                          small_length_in: float = SMALL_LENGTH_IN, present: float = 0.25,
                          absent: float = 0.1) -> list[ComponentEvidence]:
    """Perception evidence with small members' pixel shares replaced by raw core samples.

    A member shorter than about two widths covers a handful of pixels at 3.8 m; their shares
    are dominated by edges and neighbours. Its core samples decide instead: at its top
    (share 1), at the table or lower (share 0), or undecided (0.4: neither strong nor absent).
    """
    small = {c.component_id for c in design.components if c.geometry.length < small_length_in}
    if not small:
        return evidence
    cores = core_heights(frame, design, placed=placed_corners(evidence))
    out = []
    for e in evidence:
        core = cores.get(e.component_id)
        if e.component_id in small and core is not None and core.valid >= 0.6:
            top = 1.0 if core.at_top >= present else (0.0 if core.at_top <= absent else 0.4)
            e = e.model_copy(update={"at_top": top, "at_table": 1.0 - top, "occluded": 0.0,
                                     "no_depth": 0.0, "pixels": max(e.pixels, 25),
                                     "core_at_top": round(core.at_top, 3)})
        out.append(e)
    return out
