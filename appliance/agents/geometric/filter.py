"""The geometric Filter agent: keep only rectangles that can be installed framing members.

A rectangle is rejected when it lies off the frame, is detached from every design footprint,
has a size no member has, stands at a height no overlapping member has, slopes in depth
(a leaning board), sits on other lumber (stacked), or duplicates a better rectangle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from appliance.agents.geometric.geometry import (
    angle_diff,
    convex,
    heights_at,
    intersection_area,
    poly_area,
    rect_axis,
)
from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.perception.model import Rectangle

#: height hypotheses of the sweep (inches above the table)
SWEEP_IN = np.concatenate([np.arange(0.0, 12.0, 0.75), np.arange(12.0, 72.0, 2.0)])


class FilterParams(BaseModel):
    """Thresholds of the geometric Filter agent (inches unless stated)."""

    model_config = ConfigDict(extra="forbid")

    frame_margin_in: float = Field(3.0, ge=0, le=48, description="slack around the frame extent")
    min_inside_share: float = Field(0.5, ge=0, le=1, description="share of a rect on the frame")
    min_footprint_share: float = Field(
        0.25, ge=0, le=1, description="share of a rect over some member footprint (else detached)")
    min_length_in: float = Field(3.0, ge=0, le=100, description="shorter rectangles are fragments")
    max_width_factor: float = Field(3.5, ge=1, le=10, description="merged members: width x this")
    height_tolerance_in: float = Field(1.6, gt=0, le=12, description="height match tolerance")
    stacked_margin_in: float = Field(2.5, gt=0, le=24, description="above the top: stacked lumber")
    max_rise_in: float = Field(3.0, gt=0, le=48, description="height change along a rect: leaning")
    samples: int = Field(15, ge=5, le=100, description="depth samples along a rectangle")
    duplicate_overlap: float = Field(0.7, ge=0, le=1, description="overlap that makes a duplicate")


@dataclass
class _Footprint:
    cid: str
    hull: np.ndarray
    area: float
    top: float
    length: float
    width: float
    angle: float
    lo: np.ndarray
    hi: np.ndarray


def footprints(design: Design) -> list[_Footprint]:
    """Each component's footprint hull, area, top height and shape."""
    out = []
    for c in design.components:
        hull = convex(np.asarray(c.geometry.corners))
        out.append(_Footprint(c.component_id, hull, poly_area(hull), float(c.geometry.z_range[1]),
                              c.geometry.length, c.geometry.width, c.geometry.orientation_deg,
                              hull.min(axis=0), hull.max(axis=0)))
    return out


def measure_heights(frame: Frame, rects: list[Rectangle], samples: int,
                    tolerance: float = 1.0) -> dict[str, tuple[float, float] | None]:
    """(median height, rise along the long axis) of each rectangle from the raw depth, inches.

    The true height is unknown, and a raised board seen off-axis projects elsewhere than
    the same board on the table (parallax), so heights are swept: at each position along
    a rectangle the highest height hypothesis that the measured depth confirms wins.
    """
    if not rects:
        return {}
    across = np.array([-0.25, 0.0, 0.25])
    t_unit = np.linspace(-0.42, 0.42, samples)
    pts, ts, lengths = [], [], []
    for r in rects:
        centre, axis, length, width = rect_axis(np.asarray(r.corners))
        normal = np.array([-axis[1], axis[0]])
        t = t_unit * length
        p = centre + t[:, None, None] * axis + (across * width)[None, :, None] * normal
        pts.append(p.reshape(-1, 2))
        ts.append(t)
        lengths.append(length)
    flat = np.concatenate(pts)  # (R * samples * 3, 2)
    zs = SWEEP_IN
    n = len(flat)
    measured = heights_at(frame, np.tile(flat, (len(zs), 1)), np.repeat(zs, n)).reshape(len(zs), n)
    hits = (np.abs(measured - zs[:, None]) < tolerance).reshape(len(zs), len(rects), samples, 3)
    good = hits.sum(axis=3) >= 2  # (Z, R, samples)
    best = len(zs) - 1 - np.argmax(good[::-1], axis=0)  # highest confirmed hypothesis
    ok = good.any(axis=0)
    out: dict[str, tuple[float, float] | None] = {}
    for i, r in enumerate(rects):
        if ok[i].sum() < max(4, samples // 3):
            out[r.id] = None
            continue
        prof = zs[best[i]][ok[i]]
        t = ts[i][ok[i]]
        slope = np.polyfit(t, prof, 1)[0] if np.ptp(t) > 1e-6 else 0.0
        out[r.id] = (float(np.median(prof)), float(abs(slope) * lengths[i] * 0.84))
    return out


def filter_rectangles(design: Design, rects: list[Rectangle], frame: Frame | None,
                      params: FilterParams, use_depth: bool = True
                      ) -> tuple[list[str], dict[str, str]]:
    """Retained rectangle ids and, for each rejected one, why (depth checks optional)."""
    prints = footprints(design)
    x0, y0, x1, y1 = design.extent()
    m = params.frame_margin_in
    extent = convex(np.array([[x0 - m, y0 - m], [x1 + m, y0 - m], [x1 + m, y1 + m],
                              [x0 - m, y1 + m]]))
    max_top = max(f.top for f in prints)
    rejected: dict[str, str] = {}
    heights = measure_heights(frame, rects, params.samples) if use_depth and frame else {}
    scores: dict[str, float] = {}
    hulls: dict[str, np.ndarray] = {}
    for r in rects:
        hull = convex(np.asarray(r.corners))
        area = max(poly_area(hull), 1e-6)
        hulls[r.id] = hull
        length, width = max(r.size), min(r.size)
        if intersection_area(hull, extent) / area < params.min_inside_share:
            rejected[r.id] = "off the frame"
            continue
        if length < params.min_length_in:
            rejected[r.id] = f"fragment {length:.1f} in long"
            continue
        fits = [f for f in prints if angle_diff(f.angle, r.orientation_deg) <= 20.0
                and 0.35 * f.width <= width <= params.max_width_factor * f.width + 1.0
                and length <= 1.2 * f.length + 4.0]
        if not fits:
            rejected[r.id] = f"no member is {length:.1f} x {width:.1f} in at {r.orientation_deg:.0f} deg"
            continue
        lo, hi = hull.min(axis=0), hull.max(axis=0)
        near = [f for f in prints if (f.lo <= hi).all() and (f.hi >= lo).all()]
        over = [(intersection_area(hull, f.hull) / area, f) for f in near]
        over = [(s, f) for s, f in over if s > 0.05]
        if sum(s for s, _ in over) < params.min_footprint_share:
            rejected[r.id] = "detached from every member footprint"
            continue
        measured = None
        if use_depth and frame is not None:
            measured = heights.get(r.id)
        if use_depth and measured is None and r.height_in is not None:
            measured = (float(r.height_in), 0.0)
        if measured is not None:
            med, rise = measured
            tops = [f.top for s, f in over if s >= 0.15] or [f.top for _, f in over]
            if rise > params.max_rise_in:
                rejected[r.id] = f"height changes {rise:.1f} in along it: leaning board"
                continue
            if med > max_top + params.stacked_margin_in:
                rejected[r.id] = f"stands {med:.1f} in high: stacked or held lumber"
                continue
            if min(abs(med - t) for t in tops) > params.height_tolerance_in:
                rejected[r.id] = f"at {med:.1f} in, a height no member there has"
                continue
        scores[r.id] = max(s * area / (area + f.area - s * area) for s, f in over)  # best IoU
    kept = sorted(scores, key=lambda i: (-scores[i], i))
    retained: list[str] = []
    for rid in kept:
        area = poly_area(hulls[rid])
        dup = next((o for o in retained if intersection_area(hulls[rid], hulls[o])
                    >= params.duplicate_overlap * min(area, poly_area(hulls[o]))), None)
        if dup is not None:
            rejected[rid] = f"duplicates {dup}"
        else:
            retained.append(rid)
    order = {r.id: i for i, r in enumerate(rects)}
    return sorted(retained, key=order.__getitem__), rejected
