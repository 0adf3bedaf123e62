"""Type each member by its role in the frame: plates, openings, verticals, braces."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from appliance.design.geometry import separation, y_span_at
from appliance.design.members import Member

log = logging.getLogger(__name__)


@dataclass
class OpeningParts:
    """The members of one opening, by role (indices into the member list)."""

    header: int
    sill: int | None = None
    trimmers_left: list[int] = field(default_factory=list)  # outer first
    trimmers_right: list[int] = field(default_factory=list)  # outer first
    king_left: int | None = None
    king_right: int | None = None
    cripples_up: list[int] = field(default_factory=list)
    cripples_down: list[int] = field(default_factory=list)
    is_door: bool = False
    center_x: float = 0.0


@dataclass
class FrameRoles:
    """Every member's type and the structure that the names are built from."""

    types: list[str]
    bottom_plates: list[int]
    top_plates: list[int]
    studs: list[int]
    braces: list[int]
    openings: list[OpeningParts]
    blocking: list[int] = field(default_factory=list)
    side_by_side: list[int] = field(default_factory=list)  # studs touching another stud


def orientation(m: Member, tol_deg: float = 2.0) -> str:
    """'h' horizontal, 'v' vertical or 'a' angled long axis."""
    a = m.angle
    if a < tol_deg or a > 180 - tol_deg:
        return "h"
    if abs(a - 90) < tol_deg:
        return "v"
    return "a"


def _x_overlap(a: np.ndarray, b: np.ndarray) -> float:
    return min(a[2], b[2]) - max(a[0], b[0])


def _y_overlap(a: np.ndarray, b: np.ndarray) -> float:
    return min(a[3], b[3]) - max(a[1], b[1])


def _cap(m: Member, top: bool) -> np.ndarray:
    """The end of a member at its top (or bottom): its two highest (lowest) corners."""
    order = np.argsort(m.corners[:, 1])
    pick = order[-2:] if top else order[:2]
    return m.corners[pick]


def _nothing_above(k: int, members: list[Member], boxes: np.ndarray, tol: float) -> bool:
    m, box = members[k], boxes[k]
    xov = np.minimum(boxes[:, 2], box[2]) - np.maximum(boxes[:, 0], box[0])
    cand = np.nonzero((xov > tol) & (boxes[:, 3] > box[1]))[0]
    if orientation(m) == "h":
        return not any(j != k and boxes[j][1] >= box[3] - tol for j in cand)
    for j in cand:
        if j == k:
            continue
        x = float(np.clip((boxes[j][0] + boxes[j][2]) / 2, box[0] + tol, box[2] - tol))
        span = y_span_at(m.corners, x)
        if span is not None and boxes[j][1] >= span[1] - tol:
            return False
    return True


def classify(members: list[Member], tol: float) -> FrameRoles:
    """Assign the nine types; openings are found from the horizontals that bridge gaps."""
    n = len(members)
    boxes = np.array([[*m.corners.min(axis=0), *m.corners.max(axis=0)] for m in members])
    orient = [orientation(m) for m in members]
    types = [""] * n
    ymin = float(boxes[:, 1].min())
    bottoms = [k for k in range(n) if orient[k] == "h" and boxes[k][1] <= ymin + tol]
    _grow_layers(bottoms, members, boxes, orient, tol, upward=True)
    tops = [k for k in range(n) if k not in bottoms and orient[k] in "ha"
            and _nothing_above(k, members, boxes, tol)]
    _grow_layers(tops, members, boxes, orient, tol, upward=False)
    for k in bottoms:
        types[k] = "bottom_plate"
    for k in tops:
        types[k] = "top_plate"
    braces = [k for k in range(n) if not types[k] and orient[k] == "a"]
    for k in braces:
        types[k] = "diagonal_brace"
    verticals = [k for k in range(n) if orient[k] == "v"]
    horizontals = [k for k in range(n) if not types[k] and orient[k] == "h"]

    def touches_end(k: int, others: list[int], top: bool) -> bool:
        cap = _cap(members[k], top)
        return any(separation(cap, members[j].corners) <= tol for j in others)

    full = {k for k in verticals if touches_end(k, bottoms, False) and touches_end(k, tops, True)}
    blocking = _blocking(horizontals, verticals, full, members, boxes, tol)
    for k in blocking:
        types[k] = "blocking"
    horizontals = [k for k in horizontals if k not in blocking]
    openings = _openings(horizontals, verticals, full, members, boxes, bottoms, tol)
    for op in openings:
        types[op.header] = "header"
        if op.sill is not None:
            types[op.sill] = "sill_plate"
        for k in op.trimmers_left + op.trimmers_right:
            types[k] = "trimmer"
        for king in (op.king_left, op.king_right):
            if king is not None:
                types[king] = "king_stud"
        for k in op.cripples_up + op.cripples_down:
            types[k] = "cripple"
    studs = []
    for k in verticals:
        if types[k]:
            continue
        if k in full or touches_end(k, bottoms, False):
            types[k] = "stud"
            studs.append(k)
            if k not in full:
                log.info("short vertical member at x=%.3f treated as a stud", boxes[k][0])
        else:
            types[k] = "cripple"
            log.info("vertical member at x=%.3f with no opening treated as a cripple", boxes[k][0])
    for k in horizontals:
        if not types[k]:
            types[k] = "sill_plate"
    paired = [k for k in studs if any(
        j != k and types[j] in {"stud", "king_stud"} and boxes[j][0] <= boxes[k][2] + tol
        and boxes[k][0] <= boxes[j][2] + tol and _y_overlap(boxes[j], boxes[k]) > tol
        and separation(members[k].corners, members[j].corners) <= tol for j in verticals)]
    return FrameRoles(types, bottoms, tops, studs, braces, openings, blocking, paired)


def _blocking(horizontals, verticals, full, members, boxes, tol: float) -> list[int]:
    """Thin horizontals spanning from one full-height vertical to the next, with nothing
    standing on them or hanging from them: blocking and fire blocks."""
    out = []
    for k in horizontals:
        m, box = members[k], boxes[k]
        if m.width > 1.5 + tol:
            continue
        order = np.argsort(m.corners[:, 0])
        ends = (m.corners[order[:2]], m.corners[order[2:]])
        beside = [j for j in full if boxes[j][0] <= box[2] + tol and box[0] <= boxes[j][2] + tol
                  and _y_overlap(boxes[j], box) > tol]
        if not all(any(separation(e, members[j].corners) <= tol for j in beside) for e in ends):
            continue
        on_faces = [j for j in verticals if j not in full and _x_overlap(boxes[j], box) > tol
                    and (abs(boxes[j][1] - box[3]) <= tol or abs(boxes[j][3] - box[1]) <= tol)]
        if not on_faces:
            out.append(k)
    return out


def _grow_layers(seed: list[int], members, boxes, orient, tol: float, upward: bool) -> None:
    """Add side-by-side plate layers stacked directly on (under) the plates found so far."""
    changed = True
    while changed:
        changed = False
        for k in range(len(members)):
            if k in seed or orient[k] not in "ha":
                continue
            for s in list(seed):
                if orient[s] != orient[k] or abs(members[s].angle - members[k].angle) > 0.5:
                    continue
                longest = max(members[s].length, members[k].length)
                if orient[k] == "h":
                    gap = boxes[k][1] - boxes[s][3] if upward else boxes[s][1] - boxes[k][3]
                    ok = abs(gap) <= tol and _x_overlap(boxes[k], boxes[s]) >= 0.8 * longest
                else:
                    ok = (not upward and boxes[k][1] < boxes[s][1]
                          and separation(members[k].corners, members[s].corners) <= tol
                          and min(members[k].span[1], members[s].span[1])
                          - max(members[k].span[0], members[s].span[0]) >= 0.8 * longest)
                if ok:
                    seed.append(k)
                    changed = True
                    break


def _openings(horizontals, verticals, full, members, boxes, bottoms, tol) -> list[OpeningParts]:
    """Headers (top of each column of bridging horizontals), sills, and their verticals."""
    columns: list[list[int]] = []
    for k in sorted(horizontals, key=lambda k: boxes[k][0]):
        for col in columns:
            if any(_x_overlap(boxes[k], boxes[c]) >= 0.5 * min(boxes[k][2] - boxes[k][0],
                                                               boxes[c][2] - boxes[c][0])
                   for c in col):
                col.append(k)
                break
        else:
            columns.append([k])
    used: set[int] = set()
    out = []
    for col in columns:
        col.sort(key=lambda k: -boxes[k][3])
        header = col[0]
        sill = col[1] if len(col) > 1 else None
        if len(col) > 2:
            log.info("opening column with %d horizontals: extra ones treated as sills", len(col))
        hb = boxes[header]
        op = OpeningParts(header=header, sill=sill)

        def within(k: int, box) -> bool:
            return boxes[k][0] >= box[0] - tol and boxes[k][2] <= box[2] + tol

        trimmers = [k for k in verticals if k not in used and k not in full
                    and abs(boxes[k][3] - hb[1]) <= tol and within(k, hb)]
        op.cripples_up = sorted((k for k in verticals if k not in used and abs(boxes[k][1] - hb[3]) <= tol
                                 and within(k, hb)), key=lambda k: boxes[k][0])
        if sill is not None:
            sb = boxes[sill]
            op.cripples_down = sorted((k for k in verticals if k not in used
                                       and abs(boxes[k][3] - sb[1]) <= tol and within(k, sb)),
                                      key=lambda k: boxes[k][0])
            cx = (sb[0] + sb[2]) / 2
        elif trimmers:
            xs = sorted((boxes[k][0] + boxes[k][2]) / 2 for k in trimmers)
            cx = (xs[0] + xs[-1]) / 2
        else:
            cx = (hb[0] + hb[2]) / 2
        op.center_x = float(cx)
        centers = {k: (boxes[k][0] + boxes[k][2]) / 2 for k in trimmers}
        op.trimmers_left = sorted((k for k in trimmers if centers[k] < cx), key=lambda k: centers[k])
        op.trimmers_right = sorted((k for k in trimmers if centers[k] >= cx), key=lambda k: -centers[k])
        left_edge = boxes[op.trimmers_left[0]][0] if op.trimmers_left else hb[0]
        right_edge = boxes[op.trimmers_right[0]][2] if op.trimmers_right else hb[2]
        kings = [k for k in full if k not in used]
        op.king_left = next((k for k in kings if abs(boxes[k][2] - left_edge) <= tol), None)
        op.king_right = next((k for k in kings if abs(boxes[k][0] - right_edge) <= tol), None)
        op.is_door = sill is None and not any(boxes[b][0] < cx < boxes[b][2] for b in bottoms)
        used.update(trimmers, op.cripples_up, op.cripples_down,
                    {k for k in (op.king_left, op.king_right) if k is not None})
        out.append(op)
    return out
