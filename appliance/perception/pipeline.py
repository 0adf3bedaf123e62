"""The perception stage: RGB-D frame -> design-aligned rectangles + per-component evidence.

Stages (each a pure function in its own module): geometry (pixels -> design raster),
surface (true-position heights per member level), registration, partition, tracking,
evidence.

``settings.fast`` (default) is the product pipeline (design-partition rectangles);
``fast=False`` is the paper's pipeline stage by stage (``paper.py``: 6-D K-means and cluster
scoring, depth consistency per level, morphology, contours and minimum-area rectangles,
topology-aware refinement).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.perception import geometry as geo
from appliance.perception import partition as part
from appliance.perception import primitives as prim
from appliance.perception.depth_shift import top_footprints
from appliance.perception.evidence import component_evidence
from appliance.perception.model import Perception, Rectangle
from appliance.perception.paper import paper_rectangles
from appliance.perception.paper_align import Realign
from appliance.perception.people import people_boxes
from appliance.perception.profile import detect_profile
from appliance.perception.refinement import shape_of
from appliance.perception.registration import Placement, registration
from appliance.perception.segmentation import lab_image
from appliance.perception.settings import PerceptionSettings
from appliance.perception.surface import Surface, level_cells, level_maps, measure_surface
from appliance.perception.tracking import Tracker

INCH = geo.INCH


@dataclass
class Observation:
    """A frame resampled onto the design raster: colour, Lab, height (m, NaN = no depth)."""

    raster: geo.DesignRaster
    rgb: np.ndarray
    lab: np.ndarray
    height: np.ndarray
    region: np.ndarray
    on_design: np.ndarray
    extras: dict = field(default_factory=dict)


def design_mask(design: Design, raster: geo.DesignRaster, grow_in: float = 1.0) -> np.ndarray:
    """Union of the design footprints on the raster, grown by ``grow_in`` inches."""
    import cv2

    m = np.zeros((raster.height, raster.width), np.uint8)
    for c in design.components:
        geo.fill_cells(m, raster.to_px(np.asarray(c.geometry.corners)))
    k = max(int(round(grow_in * raster.px_per_inch)), 0) * 2 + 1
    return cv2.dilate(m, np.ones((k, k), np.uint8)).astype(bool)


def member_tops_m(design: Design) -> list[float]:
    """The distinct top heights of the design's members, metres above the table."""
    return sorted({round(c.geometry.z_range[1] * INCH, 5) for c in design.components})


def _rect_stats(corners: np.ndarray, obs: Observation) -> dict:
    """Height, depth coverage and Lab colour statistics inside one rectangle."""

    px = obs.raster.to_px(corners)
    x0, y0 = np.maximum(np.floor(px.min(axis=0)).astype(int), 0)
    x1 = min(int(np.ceil(px[:, 0].max())) + 1, obs.raster.width)
    y1 = min(int(np.ceil(px[:, 1].max())) + 1, obs.raster.height)
    if x1 <= x0 or y1 <= y0:
        return {"height_in": None, "depth_coverage": 0.0, "color": {}}
    roi = np.zeros((y1 - y0, x1 - x0), np.uint8)
    geo.fill_cells(roi, px, (x0, y0))
    sel = roi.astype(bool)
    hv = obs.height[y0:y1, x0:x1][sel]
    lab = obs.lab[y0:y1, x0:x1][sel]
    ok = np.isfinite(hv)
    stats: dict[str, Any] = {
        "height_in": round(float(np.median(hv[ok])) / INCH, 2) if ok.any() else None,
        "depth_coverage": round(float(ok.mean()) if hv.size else 0.0, 4), "color": {}}
    if lab.size:
        m, s = lab.mean(axis=0), lab.std(axis=0)
        stats["color"] = {"L": round(float(m[0]), 2), "a": round(float(m[1]), 2),
                          "b": round(float(m[2]), 2), "L_std": round(float(s[0]), 2)}
    return stats


def _occluded_share(corners: np.ndarray, obs: Observation, high: np.ndarray) -> float:
    """Share of a polygon whose height is well above the member tops (a person, an arm)."""
    return prim.polygon_coverage(high, obs.raster.to_px(corners))


def _to_rectangle(number: int, corners: np.ndarray, obs: Observation, held: bool) -> Rectangle:
    s = shape_of(corners)
    stats = _rect_stats(corners, obs)
    return Rectangle(
        id=f"P{number}", corners=[[round(float(x), 3), round(float(y), 3)] for x, y in corners],
        center=[round(s.center[0], 3), round(s.center[1], 3)],
        size=[round(s.length, 3), round(s.width, 3)], orientation_deg=round(s.angle, 2),
        height_in=stats["height_in"], depth_coverage=stats["depth_coverage"],
        color=stats["color"], held=held)


def _product_rectangles(design: Design, surf: Surface, raster: geo.DesignRaster,
                        region: np.ndarray, settings: PerceptionSettings,
                        placed: dict[str, np.ndarray] | None = None) -> list[np.ndarray]:
    """Design-partition rectangles of members plus member-like foreign blobs."""
    import cv2

    fps = part.footprints(design, raster, settings.core_in)
    members = part.member_rectangles(fps, surf, settings.member_min_coverage,
                                     settings.end_snap_in, placed)
    explained = np.zeros((raster.height, raster.width), np.uint8)
    for _, corners in members:
        cv2.fillPoly(explained, [np.round(raster.to_px(corners) * 16).astype(np.int32)], 1,
                     shift=4)
    g = int(round(settings.explain_grow_in * raster.px_per_inch))
    explained = cv2.dilate(explained, np.ones((2 * g + 1, 2 * g + 1), np.uint8)).astype(bool)
    shapes = part.member_shapes(design)
    min_length = max(settings.min_member_in, settings.foreign_min_share * min(s.length for s in shapes))
    foreign = part.foreign_rectangles(
        surf, raster, explained, region, shapes,
        table_tol_m=settings.table_tol_in * INCH, width_tol_in=settings.width_tol_in,
        min_length_in=min_length, tol_m=settings.height_tol_in * INCH)
    return [c for _, c in members] + foreign


def _table_region(design: Design, raster: geo.DesignRaster, workcell_margin_in: float) -> np.ndarray:
    """Cells within the design extent grown by a margin (where members can lie)."""
    x0, y0, x1, y1 = design.extent()
    xs, ys = raster.cell_centres_in()
    m = workcell_margin_in
    return (xs >= x0 - m) & (xs <= x1 + m) & (ys >= y0 - m) & (ys <= y1 + m)


def perceive(frame: Frame, design: Design, settings: PerceptionSettings | None = None,
             tracker: Tracker | None = None, profile: str = "auto",
             state: dict | None = None) -> Perception:
    """The whole perception stage for one frame; ``tracker`` keeps ids stable over frames.

    ``settings.fast`` (default) is the product pipeline (true-position heights per member
    level, design-partition rectangles); ``fast=False`` is the paper's pipeline
    (``paper.py``). ``state``
    (default: the tracker's memory) carries the previous frame's K-means centres.
    """
    import cv2

    settings = settings or PerceptionSettings()
    if state is None and tracker is not None:
        state = tracker.memory
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    K, T = frame.camera.K(), frame.camera.T()
    raster = geo.DesignRaster.around(design.extent(), settings.margin_in, settings.px_per_inch)
    tops = member_tops_m(design)
    expected = top_footprints(design, max(tops)) if settings.depth_offset else None
    decision = None
    if profile == "auto":
        decision = detect_profile(frame, settings.auto_profile)
        profile = decision.profile
    if profile not in ("indoor", "outdoor"):
        from appliance.errors import BadInputError

        raise BadInputError(None, f"unknown perception profile {profile!r} (auto|indoor|outdoor)")
    w = settings.weights(profile)

    cells = level_cells(design, raster)

    def measure(depth_m: np.ndarray, expected: list[np.ndarray] | None = None) -> Surface:
        return measure_surface(depth_m, K, T, raster, tops, settings.height_tol_in * INCH,
                               expected, settings.low_tol_in * INCH, None if
                               w.depth_consistency_in is None else w.depth_consistency_in * INCH,
                               w.depth_min_support, cells)

    surf = measure(frame.depth_m(), expected)
    m1, m2, _ = level_maps(raster, K, T, max(tops))
    rgb = cv2.remap(frame.color, m1, m2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
    lab = lab_image(rgb)
    region = surf.inside & _table_region(design, raster, settings.margin_in)
    on_design = design_mask(design, raster)
    times["observe"] = (time.perf_counter() - t0) * 1000
    t = time.perf_counter()
    placements: dict[str, Placement] = {}
    if settings.placement_search:
        t = time.perf_counter()
        reg = registration(design, raster, settings.placement)
        placements = reg.run(surf)
        times["registration"] = (time.perf_counter() - t) * 1000
        t = time.perf_counter()
    moved = {cid: p.corners for cid, p in placements.items()
             if p.status in ("on_footprint", "misplaced") and p.moved}
    if settings.fast:
        rects = _product_rectangles(design, surf, raster, region, settings, moved)
        mask_share = float(np.mean([surf.at[lv].mean() for lv in surf.levels[1:]]))
        times["segmentation_rectangles"] = (time.perf_counter() - t) * 1000
    else:  # the paper's pipeline (appliance/perception/paper.py)
        centre = -T[:3, :3].T @ T[:3, 3]  # the camera in the design frame (the solved pose)
        x0, y0, x1, y1 = design.extent()
        realign = (Realign(frame.depth_m(), K, T, measure, ((x0 + x1) / 2, (y0 + y1) / 2))
                   if settings.depth_offset else None)  # the paper's own depth alignment
        paper = paper_rectangles(design, surf, lab, raster, region, on_design, settings, profile,
                                 centre, realign)
        rects = paper.rectangles
        mask_share = float(paper.mask.mean())
        times["paper_pipeline"] = (time.perf_counter() - t) * 1000
    t = time.perf_counter()
    obs_out = Observation(raster, rgb, lab, surf.surface, region, on_design)
    if tracker is not None:
        high = np.nan_to_num(surf.surface, nan=0.0) > max(tops) + 0.1
        occl = [_occluded_share(tr.corners, obs_out, high) > 0.3 for tr in tracker.tracks]
        tracked = tracker.update(rects, occl)
    else:
        order = sorted(rects, key=lambda r: (round(r[:, 0].mean()), r[:, 1].mean()))
        tracked = [(i, r, False) for i, r in enumerate(order)]
    rectangles = [_to_rectangle(n, r, obs_out, held) for n, r, held in tracked]
    evidence = component_evidence(design, raster, surf, lab, settings, placements,
                                  reg if settings.placement_search else None)
    times["evidence"] = (time.perf_counter() - t) * 1000
    times["total"] = (time.perf_counter() - t0) * 1000
    people = people_boxes(surf.surface, raster, tops, region)
    return Perception(design=design.frame_id, profile=profile, rectangles=rectangles, people=people,
                      evidence=evidence, timings_ms={k: round(v, 2) for k, v in times.items()},
                      mask_share=round(mask_share, 4), depth_offset_px=list(surf.offset),
                      profile_auto=None if decision is None else {
                          "p_outdoor": round(decision.p_outdoor, 4), "sure": decision.sure})
