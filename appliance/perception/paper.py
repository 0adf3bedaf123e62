"""The paper's perception pipeline (Sec. III-C-2, IV-B), stage by stage, on the design raster.

1. Background suppression and hole filling: cells off the table region, and cells far above
   every member top (people, stacks), are left out; missing heights are filled from their
   neighbours.
2. Multimodal segmentation: every cell becomes ``[L, a, b, wx x, wy y, wz z]`` (CIELAB, the
   normalised raster position, the height above the table over the tallest member top) and
   K-means groups the cells. A scoring rule picks the clusters of structural material: the
   share at a member-top height (depth), the share whose colour is the frame's own lumber
   colour (learned from the cells standing at a member top, never a fixed colour), and the
   share on the design's footprints (position).
3. Depth consistency and depth-edge separation: within the selected clusters a cell counts
   only where its height is consistent with one member-top level (heights sampled where a
   surface at that level is seen, so a side face seen obliquely does not count), and each
   level gets its own mask: touching members of different heights come apart at the depth
   edge between them.
4. Morphology: closing (holes of depth noise), opening (specks), then an opening with a
   line along each of the design's member orientations separates members that touch at
   the same height (a stud ending on a plate) into rectilinear strips.
5. Contours and minimum-area rectangles: every connected strip is oriented by its
   minimum-area rectangle (Freeman & Shapira); its sides and ends are where its cross-
   section and length profiles hold half their plateau (a speck does not widen it), a strip
   whose columns end at different places is split there (a king stud beside its shorter
   trimmers), and the side facing the camera's nadir is moved back by the part of the side
   face that passed the level test (from the solved pose). The raster is the design plane
   seen with the solved pose, so rectangles come out in design inches.
   The cells are taken at their centres (a cell c spans [c, c+1)).
6. The pipeline's own depth-to-colour alignment (``paper_align``): the strips' robust common
   offset from the design members they lie along is the depth image's misregistration
   against the colour image (and so against the marker pose); where it is a camera pixel or
   more, the surface is measured again without it and stages 1-5 run again.
7. Topology-aware refinement (``refinement``): a rectangle over several parallel design
   members side by side is split along its own axis (each part with the span its own cells
   cover), side-by-side pieces of one member merge, fragments of one member merge,
   rectangles no design member could be are dropped, duplicates removed. Temporal
   consistency is the tracker's (``perceive``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from appliance.design.model import Design
from appliance.perception import primitives as prim
from appliance.perception import refinement as ref
from appliance.perception.evidence import lumber_model, lumber_pixels
from appliance.perception.geometry import INCH, DesignRaster
from appliance.perception.paper_align import Realign, robust_shift, strip_offsets
from appliance.perception.refinement import intersection, polygon_area, shape_of
from appliance.perception.segmentation import (
    assign,
    features,
    fill_holes,
    kmeans,
    score_clusters,
)
from appliance.perception.settings import PerceptionSettings, ProfileWeights
from appliance.perception.surface import Surface, level_tolerance

FIT_SAMPLES = 20000  # cells K-means is fitted on (every kept cell is then assigned)
#: share of the side-face band taken back from a member's nadir side (set on the tuning seeds
#: and on the ray-cast test scene of tests/perception: depth blur keeps part of the band out)
TRIM = 0.75
#: the span (inches along its axis, from its centre) a part of a rectangle covers, or None
Span = Callable[[np.ndarray], 'tuple[float, float] | None']


@dataclass
class PaperResult:
    """The rectangles (design inches) and the stages' intermediate results."""

    rectangles: list[np.ndarray]
    mask: np.ndarray  # the selected material region (bool, raster)
    levels: dict[float, np.ndarray]  # per member-top level: the depth-consistent mask
    selected: list[int]
    rect_levels: list[float] = field(default_factory=list)  # the level of each rectangle


def _line_kernel(length_px: int, angle_deg: float) -> np.ndarray:
    """A one-pixel line structuring element of a given length and raster angle."""
    import cv2

    n = length_px | 1
    k = np.zeros((n, n), np.uint8)
    c = n // 2
    d = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))]) * (n - 1) / 2
    cv2.line(k, (int(round(c - d[0])), int(round(c - d[1]))),
             (int(round(c + d[0])), int(round(c + d[1]))), 1, 1)
    return k


def strip_kinds(design: Design, levels: list[float], share: float,
                min_in: float) -> dict[float, dict[float, float]]:
    """Per member-top level, the raster angles of the design members at that level and the
    shortest strip kept along each: ``share`` of the shortest such member, at least
    ``min_in`` (rows run down, so a design angle a is the raster angle -a)."""
    out: dict[float, dict[float, float]] = {lv: {} for lv in levels}
    for c in design.components:
        s = shape_of(np.asarray(c.geometry.corners))
        lv = min(levels, key=lambda v: abs(v - c.geometry.z_range[1] * INCH))
        a = round(-s.angle % 180.0, 1)
        out[lv][a] = min(out[lv].get(a, np.inf), max(min_in, share * s.length))
    return out


def select_clusters(labels: np.ndarray, k: int, at_member: np.ndarray, lumber: np.ndarray,
                    on_design: np.ndarray, w: ProfileWeights) -> list[int]:
    """The clusters of structural material: mostly at a member-top height, scored."""
    score, depth = score_clusters(labels, k, at_member, lumber, on_design, w)
    return [c for c in range(k) if depth[c] >= 0.15 and score[c] >= 0.3]


def segment_material(lab: np.ndarray, surf: Surface, region: np.ndarray, on_design: np.ndarray,
                     w: ProfileWeights, clusters: int, seed: int = 0) -> tuple[np.ndarray, list[int]]:
    """Stages 1-2: the cells of the selected K-means clusters (bool raster mask)."""
    top = surf.levels[-1]
    at_member = np.zeros(region.shape, bool)
    for lv in surf.levels[1:]:
        at_member |= surf.at[lv]
    height = surf.surface
    valid = np.isfinite(height)
    keep = region & ~(valid & (np.nan_to_num(height, nan=0.0) > 2.0 * top + 0.1))
    if w.mask_inconsistent_depth:  # outdoor: the depth mask restricts the clustering
        keep &= at_member | ~valid
    idx = np.flatnonzero(keep.ravel())
    if idx.size < 40 * clusters:
        return np.zeros(region.shape, bool), []
    feats = features(lab, fill_holes(height, 5) / np.float32(top), w)
    rng = np.random.default_rng(seed)
    fit = rng.choice(idx, FIT_SAMPLES, replace=False) if idx.size > FIT_SAMPLES else idx
    centres = kmeans(feats[fit], clusters, seed=seed)
    labels = assign(feats[idx], centres)
    flat_lab = lab.reshape(-1, 3)
    tops = np.flatnonzero(at_member.ravel() & keep.ravel())
    model = lumber_model(lab, tops)
    lumber = lumber_pixels(flat_lab[idx], model).astype(float)
    selected = select_clusters(labels, clusters, at_member.ravel()[idx].astype(float), lumber,
                               on_design.ravel()[idx].astype(float), w)
    mask = np.zeros(region.size, bool)
    mask[idx[np.isin(labels, selected)]] = True
    return mask.reshape(region.shape), selected


def along(height: np.ndarray, angle_deg: float, length_px: int) -> np.ndarray:
    """Mean height along a line of ``length_px`` at a raster angle, over valid cells only
    (NaN where the line holds none): depth noise averages out along a member, while the
    step from a top face to its side face, which runs along the member, stays sharp."""
    import cv2

    valid = np.isfinite(height)
    k = _line_kernel(length_px, angle_deg).astype(np.float32)
    num = cv2.filter2D(np.where(valid, height, 0).astype(np.float32), -1, k,
                       borderType=cv2.BORDER_CONSTANT)
    den = cv2.filter2D(valid.astype(np.float32), -1, k, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den >= 0.25 * k.sum(), num / den, np.nan).astype(np.float32)


def level_mask(material: np.ndarray, surf: Surface, level: float, angle_deg: float,
               smooth_px: int, below_m: float, above_m: float) -> np.ndarray:
    """Stage 3: the material cells whose height, averaged along ``angle_deg``, is at
    ``level`` (sampled where a surface at that level is seen: a side face, lower, is not)."""
    h = along(surf.heights[level], angle_deg, smooth_px)
    with np.errstate(invalid="ignore"):
        d = h - np.float32(level)
        return material & (d >= -below_m) & (d <= above_m)


def _bins(t: np.ndarray) -> tuple[np.ndarray, float]:
    """Cell positions along an axis as bins one cell wide from the first (counted from it,
    so a grid offset by half a cell or a rounding error does not split a column)."""
    t0 = float(t.min())
    return np.round(t - t0).astype(int), t0


def _extent(t: np.ndarray, share: float) -> tuple[float, float] | None:
    """Where a profile of cell positions stays at ``share`` of its plateau (pixel edges)."""
    b, t0 = _bins(t)
    hist = np.bincount(b).astype(float)
    on = np.flatnonzero(hist >= share * np.percentile(hist[hist > 0], 75))
    return (t0 + on[0] - 0.5, t0 + on[-1] + 0.5) if on.size else None


def _runs(on: np.ndarray) -> list[tuple[int, int]]:
    """First and last index of every run of True."""
    edges = np.diff(np.r_[0, on.astype(int), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def _split_run(ends: np.ndarray, step_px: float, k: int, offset: int) -> list[tuple[int, int]]:
    """Cut a run of columns where the ends on either side (medians of ``k`` columns) differ
    by more than ``step_px``; every part keeps at least ``k`` columns."""
    n = len(ends)
    diff = np.zeros(n)
    for b in range(k, n - k + 1):
        diff[b] = np.abs(np.median(ends[b - k:b], axis=0) - np.median(ends[b:b + k], axis=0)).max()
    cuts: list[int] = []
    for b in np.argsort(-diff):
        if diff[b] <= step_px:
            break
        if all(abs(b - c) >= k for c in cuts):
            cuts.append(int(b))
    cuts = [_best_cut(ends, c, k) for c in cuts]
    bounds = [0, *sorted(cuts), n]
    return [(offset + lo, offset + hi - 1) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]


def _best_cut(ends: np.ndarray, c: int, k: int) -> int:
    """Where near ``c`` a step in the columns' ends lies: the cut that leaves both sides
    (``2k`` columns each way at most) closest to their own medians."""
    lo, hi = max(c - 2 * k, 0), min(c + 2 * k, len(ends))
    best, best_err = c, np.inf
    for b in range(max(c - k, lo + 1), min(c + k, hi - 1) + 1):
        left, right = ends[lo:b], ends[b:hi]
        err = float(np.abs(left - np.median(left, axis=0)).sum()
                    + np.abs(right - np.median(right, axis=0)).sum())
        if err < best_err:
            best, best_err = b, err
    return best


def fit_rectangles(cells: np.ndarray, share: float = 0.5, step_px: float = 24.0,
                   min_bins: int = 6, min_cols: int = 4) -> list[np.ndarray]:
    """The rectangles of a strip of cells (x, y), oriented by its minimum-area rectangle.

    Across the strip, the columns (one pixel wide, along the axis) holding at least
    ``share`` of the plateau are the member's (a ragged border or a speck does not widen
    it); neighbouring columns whose ends differ by more than ``step_px`` belong to different
    members lying side by side (a king stud beside its shorter trimmers): the strip is split
    there. Each part's ends are where its length profile stays at ``share``; sides and ends
    are on pixel edges.
    """
    import cv2

    if len(cells) < 8:
        return []
    (cx, cy), (bw, bh), ang = cv2.minAreaRect(cells)
    th = np.radians(ang if bw >= bh else ang + 90.0)
    d = np.array([np.cos(th), np.sin(th)])
    nrm = np.array([-d[1], d[0]])
    rel = cells - np.array([cx, cy], np.float32)
    u = rel @ d
    v, v0 = _bins(rel @ nrm)
    counts = np.bincount(v)
    on = counts >= share * np.percentile(counts[counts > 0], 75)
    ends = np.zeros((counts.size, 2))
    for b in np.flatnonzero(on):
        ends[b] = np.percentile(u[v == b], [2.0, 98.0])
    parts = []
    for r0, r1 in _runs(on):
        parts += _split_run(ends[r0:r1 + 1], step_px, min_bins, r0)
    c = np.array([cx, cy])
    out = []
    for b0, b1 in parts:
        if b1 - b0 + 1 < min_cols:
            continue
        sel = (v >= b0) & (v <= b1)
        ext = _extent(u[sel], share)
        if ext is None:
            continue
        (p0, p1), (q0, q1) = ext, (v0 + b0 - 0.5, v0 + b1 + 0.5)
        out.append(np.array([c + p0 * d + q0 * nrm, c + p1 * d + q0 * nrm, c + p1 * d + q1 * nrm,
                             c + p0 * d + q1 * nrm], float))
    return out


def _angle_gap(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def strip_rectangles(mask: np.ndarray, a: float, shortest_px: float, length_px: int,
                     close_px: int, min_area_px: float, part_px: int, max_turn_deg: float = 10.0
                     ) -> list[np.ndarray]:
    """Stages 4-5: a closing and an opening with a line along raster angle ``a`` (holes of
    depth noise bridged along the member, specks and crossing members cut off), then
    contours and the rectangle of each strip lying along ``a``, at least ``shortest_px``
    (raster coordinates: a cell c spans [c, c+1), as ``DesignRaster.to_px``)."""
    import cv2

    m = mask.astype(np.uint8)
    rects: list[np.ndarray] = []
    strips = cv2.morphologyEx(m, cv2.MORPH_CLOSE, _line_kernel(close_px, a))
    strips = cv2.morphologyEx(strips, cv2.MORPH_OPEN, _line_kernel(length_px, a))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(strips, connectivity=8)
    for i in range(1, n):
        if stats[i, cv2.CC_STAT_AREA] < min_area_px:
            continue
        x, y, bw, bh = stats[i, :4]
        ys, xs = np.nonzero(labels[y:y + bh, x:x + bw] == i)
        # cell centres in the raster's coordinates (cell c spans [c, c+1), see DesignRaster)
        cells = (np.column_stack([xs + x, ys + y]) + 0.5).astype(np.float32)
        for rect in fit_rectangles(cells, min_bins=part_px, min_cols=max(2, part_px * 2 // 3)):
            s = shape_of(rect)
            if (s.length >= max(shortest_px, 1.5 * s.width)
                    and _angle_gap(s.angle, a) <= max_turn_deg):
                rects.append(rect)
    return rects


def parallax_trim(rect: np.ndarray, level_m: float, below_m: float,
                  camera_m: np.ndarray) -> np.ndarray:
    """Move the side of a rectangle (design inches) that faces the camera's nadir back by
    the band of its side face that passes the level test: a side-face point up to
    ``below_m`` under the top is seen, on the level's plane, ``below x r / H`` toward the
    nadir (r its distance from the nadir, H the camera's height above it)."""
    s = shape_of(rect)
    th = np.radians(s.angle)
    nrm = np.array([-np.sin(th), np.cos(th)])
    r = np.asarray(s.center) - np.asarray(camera_m[:2]) / INCH  # nadir -> centre, inches
    height = float(camera_m[2]) - level_m
    if height <= 0:
        return rect
    toward = -float(r @ nrm)  # > 0: the +nrm side faces the nadir
    band = TRIM * below_m / height * abs(toward)
    if band <= 0 or band >= 0.5 * s.width:
        return rect
    side = np.sign(toward) * nrm
    moved = rect.copy()
    ahead = (rect - np.asarray(s.center)) @ side > 0
    moved[ahead] -= band * side
    return moved


def covered_span(corners: np.ndarray, mask: np.ndarray, raster: DesignRaster,
                 gap_in: float = 4.0) -> tuple[float, float] | None:
    """Along a rectangle's axis (inches from its centre): the longest span where at least
    half of its width is in ``mask``, gaps up to ``gap_in`` bridged; None if there is none."""
    s = shape_of(corners)
    th = np.radians(s.angle)
    d, n = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
    step = 1.0 / raster.px_per_inch
    u = np.arange(-s.length / 2 + step / 2, s.length / 2, step)
    q = np.arange(-s.width / 2 + step / 2, s.width / 2, step)
    if u.size == 0 or q.size == 0:
        return None
    pts = np.asarray(s.center) + u[:, None, None] * d + q[None, :, None] * n
    px = np.floor(raster.to_px(pts.reshape(-1, 2))).astype(int)
    ok = (px[:, 0] >= 0) & (px[:, 1] >= 0) & (px[:, 0] < raster.width) & (px[:, 1] < raster.height)
    hit = np.zeros(len(px), bool)
    hit[ok] = mask[px[ok, 1], px[ok, 0]]
    on = hit.reshape(u.size, q.size).mean(axis=1) >= 0.5
    gap = int(round(gap_in / step))
    runs, best = _runs(on), None
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and a - merged[-1][1] - 1 <= gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    for a, b in merged:
        if best is None or b - a > best[1] - best[0]:
            best = (a, b)
    if best is None:
        return None
    return float(u[best[0]] - step / 2), float(u[best[1]] + step / 2)


def split_side_by_side(rects: list[np.ndarray], polys: list[tuple[str, np.ndarray]],
                       width_tol: float, spans: list[Span] | None = None) -> list[np.ndarray]:
    """Subdivide a rectangle lying over several parallel design members side by side (a
    doubled plate, a trimmer pair) along its own axis, in the members' width proportions;
    ``spans[i](part)`` (the span of a part of rectangle i its own level's cells cover, see
    ``covered_span``) gives each part its own ends (a king stud beside its shorter trimmer)."""
    out = []
    for i, r in enumerate(rects):
        span = spans[i] if spans is not None else None
        s = shape_of(r)
        th = np.radians(s.angle)
        d, nrm = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
        under = []
        for _, poly in polys:
            ps = shape_of(poly)
            if _angle_gap(ps.angle, s.angle) <= 10 and intersection(r, poly)[0] >= 0.3 * polygon_area(poly):
                under.append((float(np.subtract(ps.center, s.center) @ nrm), ps.width))
        total = sum(w for _, w in under)
        if len(under) < 2 or abs(total - s.width) > width_tol:
            out.append(r)
            continue
        c = np.asarray(s.center)
        q = -s.width / 2
        for _, w in sorted(under):
            q1 = q + w * s.width / total
            part = _band(c, d, nrm, -s.length / 2, s.length / 2, q, q1)
            ends = span(part) if span is not None else None
            if ends is not None and ends[1] - ends[0] >= 0.3 * s.length:
                part = _band(c, d, nrm, ends[0], ends[1], q, q1)
            out.append(part)
            q = q1
    return out


def _band(c: np.ndarray, d: np.ndarray, nrm: np.ndarray, u0: float, u1: float, q0: float,
          q1: float) -> np.ndarray:
    """The rectangle [u0, u1] along ``d`` by [q0, q1] along ``nrm`` about ``c``."""
    return np.array([c + u0 * d + q0 * nrm, c + u1 * d + q0 * nrm, c + u1 * d + q1 * nrm,
                     c + u0 * d + q1 * nrm])


def _strips(design: Design, surf: Surface, lab: np.ndarray, raster: DesignRaster,
            region: np.ndarray, on_design: np.ndarray, settings: PerceptionSettings,
            profile: str, camera_m: np.ndarray) -> PaperResult:
    """Stages 1-5 on one surface: the strips' rectangles (design inches), before refinement."""
    w = settings.weights(profile)
    material, selected = segment_material(lab, surf, region, on_design, w, settings.clusters)
    ppi = raster.px_per_inch
    widths = [shape_of(np.asarray(c.geometry.corners)).width for c in design.components]
    length_px = int(round(settings.paper_strip_in * ppi))
    close_px = int(round(0.4 * settings.paper_strip_in * ppi))
    min_area = 0.5 * min(widths) * settings.min_member_in * ppi * ppi
    part_px = max(int(np.ceil(0.9 * min(widths) * ppi)), 2)  # a split leaves whole members
    kinds = strip_kinds(design, surf.levels[1:], settings.paper_min_share, settings.min_member_in)
    rects: list[np.ndarray] = []
    rect_levels: list[float] = []
    levels = {}
    for lv in surf.levels[1:]:
        above = level_tolerance(lv, surf.levels, settings.height_tol_in * INCH)
        below = min(above, settings.paper_below_in * INCH)
        levels[lv] = np.zeros(region.shape, bool)
        for a, shortest in kinds[lv].items():
            m = level_mask(material, surf, lv, a, close_px, below, above)
            levels[lv] |= m
            rects += [parallax_trim(raster.to_design(r), lv, below, camera_m) for r in
                      strip_rectangles(m, a, shortest * ppi, length_px, close_px, min_area,
                                       part_px)]
            rect_levels += [lv] * (len(rects) - len(rect_levels))
    return PaperResult(rects, material, levels, selected, rect_levels)


def paper_rectangles(design: Design, surf: Surface, lab: np.ndarray, raster: DesignRaster,
                     region: np.ndarray, on_design: np.ndarray, settings: PerceptionSettings,
                     profile: str, camera_m: np.ndarray,
                     realign: Realign | None = None) -> PaperResult:
    """The whole paper pipeline for one frame: rectangles in design inches.

    ``camera_m``: the camera centre in the design frame (metres), from the solved pose.
    ``realign`` (``paper_align.Realign``): where the strips show a depth-to-colour shift
    of a camera pixel or more, the surface is measured again with it removed and stages
    1-5 run again (:mod:`appliance.perception.paper_align`).
    """
    polys = ref.footprints(design)
    design_polys = [p for _, p in polys]
    res = _strips(design, surf, lab, raster, region, on_design, settings, profile, camera_m)
    shift = np.zeros(2)
    if realign is not None:
        shift, told = robust_shift(*strip_offsets(res.rectangles, design_polys))
        again = realign(shift, told, surf)
        if again is not None:
            res = _strips(design, again, lab, raster, region, on_design, settings, profile,
                          camera_m)
            shift, _ = robust_shift(*strip_offsets(res.rectangles, design_polys))
    rects = [r - shift for r in res.rectangles]
    union = np.zeros(region.shape, bool)
    for m in res.levels.values():
        union |= m

    def coverage(corners_in: np.ndarray) -> float:
        return prim.polygon_coverage(union, raster.to_px(corners_in))

    def on_footprints(corners_in: np.ndarray) -> float:
        return prim.polygon_coverage(on_design, raster.to_px(corners_in))

    spans: list[Span] = [partial(covered_span, mask=res.levels[lv], raster=raster)
                         for lv in res.rect_levels]
    out = split_side_by_side(rects, polys, settings.width_tol_in, spans)
    out = ref.merge_fragments(out, polys, coverage, settings.width_tol_in, settings.merge_gap_in)
    out = ref.merge_side_by_side(out, polys, settings.width_tol_in)
    sizes = ref.member_sizes(design)
    out = [r for r in out if ref.plausible(r, sizes, settings.width_tol_in, settings.min_member_in)
           and on_footprints(r) >= 0.5]
    out = ref.dedupe(out, settings.width_tol_in)
    return PaperResult(out, res.mask, res.levels, res.selected)
