"""Per-member features for the learned Match agent: what the colour and depth crop of each
design member's footprint shows, and how the perception rectangles cover it.

The depth part is the geometric agent's own raw-depth sampling (the width profile across the
member and its core samples), taken relative to the member's top height; the colour part is
the mean and spread of the RGB samples on the footprint; the rectangle part is the best
overlap of a perception rectangle with the footprint and its height. Everything is a float32
row per member, in design order, so training and the box compute exactly the same thing.
"""

from __future__ import annotations

import numpy as np

from appliance.agents.geometric.evidence import (
    ACROSS,
    core_heights,
    placed_corners,
    width_profiles,
)
from appliance.agents.geometric.geometry import convex, intersection_area, poly_area, project
from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.perception.model import Perception

EVIDENCE = ("at_top", "at_table", "occluded", "no_depth", "lumber_color")
NAMES: tuple[str, ...] = (
    tuple(f"profile_{i}" for i in range(ACROSS)) + ("profile_valid", "core_at_top", "core_valid")
    + EVIDENCE + ("rgb_mean_r", "rgb_mean_g", "rgb_mean_b", "rgb_std", "rect_overlap",
                  "rect_height", "length_ft", "width_in"))
N_FEATURES = len(NAMES)
FLOOR_IN = -8.0  # a missing height counts as this far below the top (deeper is the same)


def _colour(frame: Frame, design: Design) -> np.ndarray:
    """(members, 4): mean R, G, B in [0, 1] and their pooled spread on each footprint."""
    out = np.zeros((len(design.components), 4), np.float32)
    h, w = frame.color.shape[:2]
    t = np.linspace(0.15, 0.85, 5)
    ss, tt = (m.reshape(-1, 1) for m in np.meshgrid(t, t))
    for i, c in enumerate(design.components):
        cr = np.asarray(c.geometry.corners, dtype=float)
        pts = cr[0] + ss * (cr[1] - cr[0]) + tt * (cr[3] - cr[0])
        px = np.round(project(frame.camera, pts, float(c.geometry.z_range[1]))).astype(int)
        ok = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        if ok.any():
            rgb = frame.color[px[ok, 1], px[ok, 0]].astype(np.float32) / 255.0
            out[i, :3] = rgb.mean(axis=0)
            out[i, 3] = rgb.std(axis=0).mean()
    return out


def overlaps(design: Design, perception: Perception) -> np.ndarray:
    """(members, rectangles): the share of each member's footprint each rectangle covers."""
    hulls = [convex(np.asarray(r.corners, dtype=float)) for r in perception.rectangles]
    out = np.zeros((len(design.components), len(hulls)), np.float32)
    for i, c in enumerate(design.components):
        foot = convex(np.asarray(c.geometry.corners, dtype=float))
        area = max(poly_area(foot), 1e-6)
        for j, hull in enumerate(hulls):
            out[i, j] = min(intersection_area(foot, hull) / area, 1.0)
    return out


def _rectangles(design: Design, perception: Perception, share: np.ndarray) -> np.ndarray:
    """(members, 2): the largest share of the footprint one rectangle covers, and that
    rectangle's height above the member's top (0 without a height, or without a rectangle)."""
    out = np.zeros((len(design.components), 2), np.float32)
    if share.shape[1] == 0:
        return out
    best = share.argmax(axis=1)
    for i, c in enumerate(design.components):
        out[i, 0] = share[i, best[i]]
        height = perception.rectangles[best[i]].height_in
        if height is not None and out[i, 0] > 0:
            out[i, 1] = float(np.clip(height - float(c.geometry.z_range[1]), FLOOR_IN, 4.0))
    return out


def member_features(frame: Frame, design: Design, perception: Perception,
                    share: np.ndarray | None = None) -> np.ndarray:
    """(members, N_FEATURES) float32, in design order (`share`: overlaps(), if computed)."""
    placed = placed_corners(perception.evidence)
    profiles = width_profiles(frame, design, placed=placed)
    cores = core_heights(frame, design, placed=placed)
    evidence = {e.component_id: e for e in perception.evidence}
    colour = _colour(frame, design)
    rects = _rectangles(design, perception,
                        overlaps(design, perception) if share is None else share)
    rows = []
    for i, c in enumerate(design.components):
        prof = profiles[c.component_id]
        rel = np.asarray(prof.heights, dtype=np.float32) - prof.top
        rel = np.clip(np.nan_to_num(rel, nan=FLOOR_IN), FLOOR_IN, 4.0)
        core = cores[c.component_id]
        ev = evidence.get(c.component_id)
        rows.append(np.concatenate([
            rel, [float(prof.valid), core.at_top, core.valid],
            [float(getattr(ev, k, 0.0)) if ev is not None else 0.0 for k in EVIDENCE],
            colour[i], rects[i],
            [c.geometry.length / 12.0, c.geometry.width]]).astype(np.float32))
    return np.stack(rows) if rows else np.zeros((0, N_FEATURES), np.float32)
