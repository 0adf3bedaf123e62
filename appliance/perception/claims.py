"""Two members found on one board: which keeps it (registration's claims).

A board two members' searches both found is one member's: the one whose own mark is empty
(the other is seen on its footprint), else the better explained, else the one nearer its
footprint; one board between two empty marks of alike members is misplaced for both.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from appliance.perception.lay import Frame, covers
from appliance.perception.placement import Params, Placement, Registrar


def crossing(comps: list) -> set[tuple[str, str]]:
    """Pairs of members whose design footprints overlap (crossing or stacked): both may be
    found on shared cells."""
    import cv2

    out = set()
    polys = [(c.component_id, np.asarray(c.geometry.corners, np.float32)) for c in comps]
    for i, (ia, pa) in enumerate(polys):
        for ib, pb in polys[i + 1:]:
            inter, _ = cv2.intersectConvexConvex(pa, pb)
            if inter > 0.05:
                out |= {(ia, ib), (ib, ia)}
    return out


def resolve(reg: Registrar, out: dict[str, Placement],
            ctx: dict[str, Frame] | None = None) -> dict[str, Placement]:
    """Two boards found on one place: the better explained keeps it, the other is not
    found (a neighbour turned or shifted into an empty slot is not that slot's board). A
    member that gives up a board while its own mark is not seen empty (its board is there,
    turned or half hidden) is registered again without the other's board (``ctx``)."""
    import cv2

    found = [p for p in out.values() if p.status in ("on_footprint", "misplaced") and (
        p.moved or p.status == "misplaced")]
    found += [p for p in out.values() if p.status == "on_footprint" and not p.moved]
    for i, a in enumerate(found):
        if out[a.component_id].status == "not_found":
            continue
        pa = a.corners.astype(np.float32)
        area_a = float(cv2.contourArea(pa))
        for b in found[i + 1:]:
            if out[b.component_id].status == "not_found" or (
                    a.component_id, b.component_id) in reg.crossing:
                continue
            pb = b.corners.astype(np.float32)
            if pa[:, 0].max() < pb[:, 0].min() or pb[:, 0].max() < pa[:, 0].min() or \
                    pa[:, 1].max() < pb[:, 1].min() or pb[:, 1].max() < pa[:, 1].min():
                continue
            inter, _ = cv2.intersectConvexConvex(pa, pb)
            if inter <= reg.p.conflict * min(area_a, float(cv2.contourArea(pb))):
                continue
            if _shared(reg, a, b):
                continue
            loser = _loser(reg.p, a, b)
            if loser.design_coverage >= reg.p.found:
                if loser.status != "misplaced":
                    continue  # it is seen on its own footprint as well: fit noise
                # seen on its own footprint: it lies there, the board beside it is the other's
                out[loser.component_id] = replace(
                    loser, status="on_footprint", coverage=loser.design_coverage,
                    offset_in=(0.0, 0.0), angle_deg=0.0,
                    corners=reg.design_corners[loser.component_id])
            else:
                winner = b if loser is a else a
                out[loser.component_id] = _again(reg, loser, winner, ctx) or replace(
                    loser, status="not_found", offset_in=(0.0, 0.0), angle_deg=0.0,
                    corners=reg.design_corners[loser.component_id])
            if loser is a:
                break
    return out


def _again(reg: Registrar, loser: Placement, winner: Placement,
           ctx: dict[str, Frame] | None) -> Placement | None:
    """The loser registered without the winner's board, when its own mark is taken (not
    seen empty) and it is then found on its mark, as a crew lays it; else None."""
    if ctx is None or loser.footprint_empty >= reg.p.mark_taken:
        return None
    w, o = reg.by_id[loser.component_id], reg.by_id[winner.component_id]
    ex = covers(w, o, winner.angle_deg, np.asarray(winner.offset_in, float))
    if not ex.any():
        return None
    again = reg.one(w, ctx[loser.component_id], ex)
    if again.status != "on_footprint":
        return None
    return replace(again, footprint_empty=loser.footprint_empty)


def _shared(reg: Registrar, a: Placement, b: Placement) -> bool:
    """One board between two empty marks of members alike (same length and width),
    explained about as well by either: it is misplaced, but whose board it is cannot be
    seen; both members are reported misplaced (neither is installed, a board lies off
    both marks) rather than one of them silently absent."""
    p = reg.p
    wa, wb = reg.by_id[a.component_id], reg.by_id[b.component_id]
    return (a.status == b.status == "misplaced"
            and max(a.design_coverage, b.design_coverage) < p.found
            and min(a.footprint_empty, b.footprint_empty) >= p.seen_empty
            and abs(wa.half - wb.half) < 0.25 and abs(wa.width - wb.width) < 0.25
            and abs(a.coverage - b.coverage) <= p.same_coverage)


def _loser(p: Params, a: Placement, b: Placement) -> Placement:
    """Of two boards found on one place, the one that gives it up: the one also seen on
    its own footprint (the board there left an empty mark: the other's), else the less
    explained, or, explained about as well, the one that would have to lie farther from
    its own footprint (a crew slides a board from the nearest mark, not past another)."""
    if (a.design_coverage >= p.found) != (b.design_coverage >= p.found):
        return a if a.design_coverage >= p.found else b  # the board left the empty mark
    for x, y in ((a, b), (b, a)):  # the same when one mark is seen empty and the other
        if x.footprint_empty >= p.seen_empty and y.footprint_empty < p.mark_taken:
            return y  # is taken (its board there, turned or half hidden)
    if abs(a.coverage - b.coverage) > p.same_coverage:
        return a if a.coverage < b.coverage else b

    def far(x: Placement) -> float:
        return math.hypot(*x.offset_in) / p.tol_offset_in + abs(x.angle_deg) / p.tol_angle_deg

    return a if far(a) > far(b) else b


def entered(reg: Registrar, out: dict[str, Placement]) -> dict[str, Placement]:
    """A board slid along its length is misplaced by the stretch it enters past its mark's
    end. When boards found off their own marks cover most of that stretch, it is theirs
    (two boards cannot lie in one place): the member is measured on its mark."""
    import cv2

    p = reg.p
    boards = {cid: q.corners.astype(np.float32) for cid, q in out.items() if q.status == "misplaced"}
    for cid, q in list(out.items()):
        if q.status != "misplaced":
            continue
        w = reg.by_id[cid]
        off = np.asarray(q.offset_in, float)
        along, across = float(off @ w.axis), float(off @ w.normal)
        if abs(along) < p.min_along_in or abs(across) > p.tol_offset_in or abs(
                q.angle_deg) > p.tol_angle_deg:
            continue  # not a slide along alone
        toward = w.axis * math.copysign(1.0, along)
        base = w.center + across * w.normal
        side = w.normal * (w.width / 2)
        near, far = base + toward * w.half, base + toward * (w.half + abs(along))
        stretch = np.array([near - side, far - side, far + side, near + side], np.float32)
        covered = sum(cv2.intersectConvexConvex(stretch, b)[0] for o, b in boards.items() if o != cid)
        if covered >= 0.5 * abs(along) * w.width:
            out[cid] = replace(reg.placed(w, q.coverage, q.design_coverage, q.angle_deg, across, 0.0),
                               footprint_empty=q.footprint_empty)
    return out
