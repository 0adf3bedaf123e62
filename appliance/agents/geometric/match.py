"""The geometric Match agent: the paper's ordered matching as optimal assignments.

Stages follow Appendix A 3.2 (horizontals bottom to top, opening verticals, the remaining
studs, diagonals); each stage solves one linear assignment between that stage's design
footprints and the rectangles still free, with costs from overlap, centre-line distance,
orientation and size. Members that share one footprint (stacked layers) form one slot. The
decision for a member then weighs its rectangle against its own depth evidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import linear_sum_assignment

from appliance.agents.geometric.evidence import CoreHeights, WidthProfile, registered
from appliance.agents.geometric.geometry import (
    angle_diff,
    axis_offsets,
    convex,
    intersection_area,
    poly_area,
)
from appliance.agents.schemas import ComponentMatch, MatchReply
from appliance.design.model import Component, Design
from appliance.perception.coverage import covered
from appliance.perception.model import ComponentEvidence, Rectangle

#: Appendix A 3.2: the order in which member kinds are matched.
STAGES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("horizontals", ("bottom_plate", "sill_plate", "header", "top_plate", "blocking")),
    ("opening verticals", ("king_stud", "trimmer", "cripple")),
    ("studs", ("stud",)),
    ("diagonals", ("diagonal_brace",)),
)
INFEASIBLE = 1e3


class MatchParams(BaseModel):
    """Thresholds of the geometric Match agent."""

    model_config = ConfigDict(extra="forbid")

    min_purity: float = Field(0.3, ge=0, le=1, description="share of a rect on the footprint")
    min_coverage: float = Field(0.08, ge=0, le=1, description="share of the footprint covered")
    centre_tolerance_in: float = Field(0.75, ge=0, le=12, description="free centre-line offset")
    max_angle_deg: float = Field(20.0, ge=0, le=90, description="orientation gate")
    unassigned_cost: float = Field(1.6, gt=0, le=10, description="cost of leaving a slot free")
    good_quality: float = Field(0.5, ge=0, le=1, description="rect fit that counts as a match")
    merge_coverage: float = Field(0.6, ge=0, le=1, description="footprint share inside a merge")
    present_share: float = Field(0.55, ge=0, le=1, description="top-height share: installed")
    support_share: float = Field(0.3, ge=0, le=1, description="top share enough with a rect")
    min_visible: float = Field(0.2, ge=0, le=1, description="visible share to judge by depth")
    min_pixels: int = Field(12, ge=1, description="fewer visible pixels: depth cannot judge")
    blind_no_depth: float = Field(0.6, ge=0, le=1, description="no-depth share: depth is blind")
    core_present: float = Field(
        0.25, ge=0, le=1, description="small member: raw core samples at its top that mean there")
    core_absent: float = Field(
        0.1, ge=0, le=1, description="small member: at most this many at its top means absent")
    colour_present: float = Field(0.8, ge=0, le=1, description="lumber-colour share: present")
    colour_table_fp: float = Field(
        0.15, ge=0, le=1, description="colour decides only if the table passes as lumber less")


@dataclass
class _Slot:
    members: list[Component]
    hull: np.ndarray
    area: float
    center: np.ndarray
    angle: float
    width: float
    length: float
    grown: np.ndarray  # footprint grown by the position tolerance
    stage: int


@dataclass
class _Fit:
    rect: str | None = None
    quality: float = 0.0
    merged: bool = False
    notes: list[str] = field(default_factory=list)


def _slots(design: Design, tol: float) -> list[_Slot]:
    """Group members sharing one footprint (stacked layers) into slots."""
    stage_of = {t: i for i, (_, types) in enumerate(STAGES) for t in types}
    slots: dict[tuple, _Slot] = {}
    for c in design.components:
        key = (c.type, tuple(round(v, 1) for v in c.geometry.bounding_box))
        if key in slots:
            slots[key].members.append(c)
            continue
        hull = convex(np.asarray(c.geometry.corners))
        center = np.asarray(c.geometry.center, float)
        grown = convex(np.concatenate([hull + d for d in ((tol, tol), (tol, -tol), (-tol, tol),
                                                          (-tol, -tol))]))
        slots[key] = _Slot([c], hull, poly_area(hull), center, c.geometry.orientation_deg,
                           c.geometry.width, c.geometry.length, grown, stage_of.get(c.type, 3))
    for s in slots.values():
        s.members.sort(key=lambda c: c.geometry.z_range[1])
    return list(slots.values())


def _cost(slot: _Slot, rect: Rectangle, hull: np.ndarray, area: float,
          p: MatchParams) -> tuple[float, float]:
    """(assignment cost, share of the footprint's area inside the rectangle) for a slot."""
    if angle_diff(slot.angle, rect.orientation_deg) > p.max_angle_deg:
        return INFEASIBLE, 0.0
    pur = intersection_area(slot.grown, hull) / max(area, 1e-6)
    along = np.array([axis_offsets(q, slot.center, slot.angle)[0] for q in hull])
    half = slot.length / 2.0
    cov = max(0.0, min(along.max(), half) - max(along.min(), -half)) / max(slot.length, 1e-6)
    area_cov = intersection_area(slot.hull, hull) / max(slot.area, 1e-6)
    if pur < p.min_purity or cov < p.min_coverage:
        return INFEASIBLE, area_cov
    _, perp = axis_offsets(np.asarray(rect.center), slot.center, slot.angle)
    off = min(max(0.0, abs(perp) - p.centre_tolerance_in) / max(slot.width, 1.0), 2.0)
    wdiff = min(abs(min(rect.size) - slot.width) / max(slot.width, 1.0), 2.0)
    dtheta = angle_diff(slot.angle, rect.orientation_deg) / 30.0
    return 2.0 - cov - pur + 0.5 * off + 0.3 * wdiff + dtheta, area_cov


def assign(design: Design, rects: list[Rectangle], p: MatchParams) -> dict[str, _Fit]:
    """Stage by stage optimal assignment; then merged rectangles for members left over."""
    slots = _slots(design, p.centre_tolerance_in)
    hulls = {r.id: convex(np.asarray(r.corners)) for r in rects}
    areas = {rid: max(poly_area(h), 1e-6) for rid, h in hulls.items()}
    costs = np.full((len(slots), len(rects)), INFEASIBLE)
    cover = np.zeros((len(slots), len(rects)))
    for i, s in enumerate(slots):
        x0, y0 = s.hull.min(axis=0)
        x1, y1 = s.hull.max(axis=0)
        for j, r in enumerate(rects):
            h = hulls[r.id]
            if h[:, 0].max() < x0 or h[:, 0].min() > x1 or h[:, 1].max() < y0 or h[:, 1].min() > y1:
                continue
            costs[i, j], cover[i, j] = _cost(s, r, h, areas[r.id], p)
    fits: dict[int, _Fit] = {i: _Fit() for i in range(len(slots))}
    free = set(range(len(rects)))
    for stage in range(len(STAGES)):
        rows = [i for i, s in enumerate(slots) if s.stage == stage]
        cols = sorted(free)
        if not rows or not cols:
            continue
        sub = costs[np.ix_(rows, cols)]
        dummy = np.full((len(rows), len(rows)), INFEASIBLE)
        np.fill_diagonal(dummy, p.unassigned_cost)
        r_idx, c_idx = linear_sum_assignment(np.hstack([sub, dummy]))
        for a, b in zip(r_idx, c_idx, strict=True):
            if b < len(cols) and sub[a, b] < INFEASIBLE:
                j = cols[b]
                fits[rows[a]] = _Fit(rects[j].id, max(0.0, 1.0 - sub[a, b] / 2.0))
                free.discard(j)
    for i, fit in fits.items():
        if fit.rect is None or fit.quality < p.good_quality:
            j = int(np.argmax(cover[i])) if len(rects) else -1
            if j >= 0 and cover[i, j] >= p.merge_coverage and angle_diff(
                    slots[i].angle, rects[j].orientation_deg) <= p.max_angle_deg:
                fits[i] = _Fit(rects[j].id, cover[i, j] * 0.8, merged=True)
    out: dict[str, _Fit] = {}
    for i, s in enumerate(slots):
        for c in s.members:
            out[c.component_id] = fits[i]
    return out


def _layer_hidden(c: Component, design_slot: list[Component]) -> bool:
    """Whether a stacked layer lies under another layer of its slot."""
    return any(o.geometry.z_range[0] >= c.geometry.z_range[1] - 1e-6 for o in design_slot)


def decide(c: Component, fit: _Fit, ev: ComponentEvidence | None, hidden: bool,
           p: MatchParams, profile: WidthProfile | None = None,
           table_fp: float | None = None, core: CoreHeights | None = None) -> ComponentMatch:
    """One member's decision from its rectangle fit and its own depth evidence.

    ``table_fp``: in this frame, the share of seen-empty footprints whose colour passes
    as lumber; colour decides a depth-blind member only where the table does not look
    like lumber (a tarp, steel), never on a plywood table.
    """
    rect_ok = fit.rect is not None and fit.quality >= p.good_quality
    status, matched, why = "not_matched", None, ""
    if ev is not None and getattr(ev, "placement", None) == "misplaced":
        dx, dy = getattr(ev, "offset_in", None) or (0.0, 0.0)
        why = (f"a board lies {float(np.hypot(dx, dy)):.1f} in and "
               f"{abs(float(getattr(ev, 'angle_deg', 0.0))):.1f} deg off its footprint "
               f"(offset {dx:+.1f}, {dy:+.1f} in): outside a crew's tolerance, misplaced")
        return ComponentMatch(component_id=c.component_id, match_status="misplaced",
                              matched_to=None, design_rectangle_id=None, reason=why[:400])
    if profile is not None and profile.sunken() and not registered(ev):
        why = ("depth across its width is not at its top ("
               + ", ".join(f"{h:.1f}" for h in profile.heights)
               + " in): an empty place beside a neighbour's side face")
        if fit.rect:
            why += f"; rect {fit.rect} not trusted"
    elif ev is not None and ev.pixels > 0:
        visible = max(0.0, 1.0 - ev.occluded - ev.no_depth)
        top = ev.at_top / visible if visible > 1e-6 else 0.0
        depth_ok = visible >= p.min_visible and ev.pixels * visible >= p.min_pixels
        where = f"depth: {top:.0%} of visible {visible:.0%} at its top height"
        if depth_ok and covered(ev, float(c.geometry.z_range[1])):
            depth_ok, hidden = False, True
        if depth_ok and top >= p.present_share:
            status = "matched_with_high_confidence" if rect_ok and not fit.merged else (
                "uncertain_merge" if fit.merged else "partial_match")
            matched = fit.rect if fit.rect and (rect_ok or fit.merged) else None
            why = f"{where}; " + (f"rect {fit.rect} fits ({fit.quality:.2f})" if matched
                                  else "no own rectangle")
        elif depth_ok and top >= p.support_share and rect_ok:
            status, matched = "partial_match", fit.rect
            why = f"{where}; rect {fit.rect} fits ({fit.quality:.2f})"
        elif depth_ok:
            why = f"{where}: table or lower surface" + (
                f"; rect {fit.rect} not trusted" if fit.rect else "")
        elif hidden:
            status, why = "unclear", "covered by a higher surface (a layer on it)"
        elif rect_ok:
            status, matched = "partial_match", fit.rect
            why = f"occluded ({ev.occluded:.0%}); rect {fit.rect} fits ({fit.quality:.2f})"
        elif core is not None and core.valid >= 0.6 and ev.occluded < 0.3 and (
                core.at_top >= p.core_present or core.at_top <= p.core_absent):
            present = core.at_top >= p.core_present
            status = "partial_match" if present else "not_matched"
            why = (f"too few pixels for shares ({ev.pixels}); {core.at_top:.0%} of raw depth "
                   f"samples in its core at its top height")
        elif (table_fp is not None and table_fp <= p.colour_table_fp
              and ev.no_depth >= p.blind_no_depth and ev.occluded < 0.2
              and ev.lumber_color >= p.colour_present):
            status = "partial_match"
            why = (f"depth blind here (no depth {ev.no_depth:.0%}); {ev.lumber_color:.0%} looks "
                   f"like lumber where the table does only {table_fp:.0%}")
        else:
            status = "unclear"
            why = f"footprint occluded {ev.occluded:.0%}, no depth {ev.no_depth:.0%}"
    elif hidden:
        status, why = "unclear", "lower layer hidden under its upper layer"
    elif fit.rect is not None and fit.quality >= 0.6 and not fit.merged:
        status, matched = "matched_with_high_confidence", fit.rect
        why = f"rect {fit.rect} fits its footprint ({fit.quality:.2f})"
    elif fit.rect is not None and (rect_ok or fit.merged):
        status, matched = ("uncertain_merge" if fit.merged else "partial_match"), fit.rect
        why = f"rect {fit.rect} covers it ({fit.quality:.2f})"
    else:
        why = "no rectangle at its footprint"
    return ComponentMatch(component_id=c.component_id, match_status=status,  # type: ignore[arg-type]
                          matched_to=matched, design_rectangle_id=None, reason=why[:400])


def table_colour_fp(evidence: list[ComponentEvidence], min_refs: int = 3) -> float | None:
    """Mean lumber-colour share over footprints seen empty (table visible), if enough."""
    refs = []
    for e in evidence:
        visible = 1.0 - e.occluded - e.no_depth
        if e.pixels > 0 and visible >= 0.5 and e.at_table >= 0.8 * visible:
            refs.append(e.lumber_color)
    return float(sum(refs) / len(refs)) if len(refs) >= min_refs else None


def match_components(design: Design, rects: list[Rectangle],
                     evidence: list[ComponentEvidence], p: MatchParams,
                     excluded: list[str] | None = None,
                     profiles: dict[str, WidthProfile] | None = None,
                     cores: dict[str, CoreHeights] | None = None) -> MatchReply:
    """The Match agent's reply for every design component."""
    profiles = profiles or {}
    cores = cores or {}
    table_fp = table_colour_fp(evidence)
    fits = assign(design, rects, p)
    ev_by = {e.component_id: e for e in evidence}
    by_slot: dict[tuple, list[Component]] = {}
    for c in design.components:
        by_slot.setdefault((c.type, tuple(round(v, 1) for v in c.geometry.bounding_box)),
                           []).append(c)
    heights = {r.id: r.height_in for r in rects}
    matches = []
    for index, c in enumerate(design.components):
        slot = by_slot[(c.type, tuple(round(v, 1) for v in c.geometry.bounding_box))]
        ev = ev_by.get(c.component_id)
        fit = fits[c.component_id]
        hidden = len(slot) > 1 and _layer_hidden(c, slot) and (ev is None or ev.occluded > 0.5)
        seen_h = heights.get(fit.rect) if fit.rect else None
        if len(slot) > 1 and ev is None and seen_h is not None:
            seen = min(slot, key=lambda o: abs(o.geometry.z_range[1] - seen_h))
            hidden = c.geometry.z_range[1] < seen.geometry.z_range[1]
            if c.geometry.z_range[1] > seen.geometry.z_range[1]:
                fit = _Fit(None, 0.0)
        m = decide(c, fit, ev, hidden, p, profiles.get(c.component_id), table_fp,
                   cores.get(c.component_id))
        m.design_rectangle_id = f"rect_{index:03d}"
        matches.append(m)
    return MatchReply(filtered_rectangles=sorted(excluded or []), component_matches=matches)
