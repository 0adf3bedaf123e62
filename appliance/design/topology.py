"""Topology: contacts between members and the assembly rules A^dk derived from them.

Rules are data (`{"rule", "requires", "relation"}`); prerequisites are their union. The
rules follow support (a member goes on what it rests on or what carries it) and attachment
(a trimmer is nailed to its king stud, a sill between trimmers, a brace let into what it
crosses), plus layer order within a group.
"""

from __future__ import annotations

import numpy as np

from appliance.design.classify import orientation
from appliance.design.geometry import overlaps, separation, touches
from appliance.design.members import Member
from appliance.design.naming import Named
from appliance.errors import BadInputError

VERTICAL_TYPES = {"stud", "king_stud", "trimmer", "cripple"}


def _end_caps(m: Member) -> tuple[np.ndarray, np.ndarray]:
    """The two ends of a member along its long axis (pairs of corners)."""
    order = np.argsort(m.corners @ m.d)
    return m.corners[order[:2]], m.corners[order[2:]]


def _y_cap(m: Member, top: bool) -> np.ndarray:
    order = np.argsort(m.corners[:, 1])
    return m.corners[order[-2:]] if top else m.corners[order[:2]]


def connected(named: list[Named], members: list[Member], z: dict[str, tuple[float, float]],
              tol: float) -> dict[str, list[str]]:
    """Components whose footprints touch or overlap and whose z ranges meet."""
    out: dict[str, list[str]] = {n.component_id: [] for n in named}
    boxes = np.array([np.r_[members[n.member].corners.min(0), members[n.member].corners.max(0)]
                      for n in named])
    near = ((boxes[:, None, 0] <= boxes[None, :, 2] + tol) & (boxes[None, :, 0] <= boxes[:, None, 2] + tol)
            & (boxes[:, None, 1] <= boxes[None, :, 3] + tol) & (boxes[None, :, 1] <= boxes[:, None, 3] + tol))
    for i, j in zip(*np.nonzero(np.triu(near, 1)), strict=True):
        a, b = named[int(i)], named[int(j)]
        za, zb = z[a.component_id], z[b.component_id]
        if za[0] > zb[1] + tol or zb[0] > za[1] + tol:
            continue
        if a.member == b.member or touches(members[a.member].corners, members[b.member].corners, tol):
            out[a.component_id].append(b.component_id)
            out[b.component_id].append(a.component_id)
    return out


def derive_rules(named: list[Named], members: list[Member], links: dict[str, list[str]],
                 tol: float) -> dict[str, list[dict]]:
    """The A^dk rules of every component, from contacts, types and layers."""
    by_id = {n.component_id: n for n in named}
    by_group: dict[tuple[str, int], str] = {(n.group_id, n.index): n.component_id
                                            for n in named if n.group_id}
    rules: dict[str, list[dict]] = {n.component_id: [] for n in named}

    def add(cid: str, rule: str, relation: str, req: list[str]) -> None:
        req = sorted(set(r for r in req if r != cid))
        if req:
            rules[cid].append({"rule": rule, "requires": req, "relation": relation})

    for c in named:
        m = members[c.member]
        near = [by_id[o] for o in links[c.component_id]]
        if c.group_id and c.index > 1:
            add(c.component_id, "layer_order", "layer", [by_group[(c.group_id, c.index - 1)]])
        if c.type in VERTICAL_TYPES:
            cap = _y_cap(m, top=False)
            below = [o.component_id for o in near if o.type not in VERTICAL_TYPES
                     and o.type != "diagonal_brace"
                     and separation(cap, members[o.member].corners) <= tol
                     and members[o.member].corners[:, 1].mean() < m.corners[:, 1].mean()]
            add(c.component_id, "rests_on", "support", below)
        if c.type == "trimmer" and c.index == 1:
            kings = [o.component_id for o in near if o.type == "king_stud"]
            add(c.component_id, "trimmer_against_king", "attachment", kings)
        carries = c.type in {"top_plate", "header", "sill_plate"} and c.ply == 0 and c.index == 1
        if c.type == "bottom_plate" or not carries:
            pass
        else:
            under = [o.component_id for o in near if o.type in VERTICAL_TYPES
                     and separation(_y_cap(members[o.member], top=True), m.corners) <= tol
                     and members[o.member].corners[:, 1].mean() < m.corners[:, 1].mean()]
            add(c.component_id, "carried_by", "support", under)
            ends = _end_caps(m)
            at_ends = [o.component_id for o in near if o.type in VERTICAL_TYPES
                       and orientation(members[o.member]) == "v"
                       and any(separation(e, members[o.member].corners) <= tol for e in ends)]
            if c.type == "sill_plate":
                add(c.component_id, "sill_between_trimmers", "attachment", at_ends)
            elif c.type == "header" and not under:
                add(c.component_id, "header_between_kings", "attachment", at_ends)
        if c.type == "blocking" and c.ply == 0:
            ends = _end_caps(m)
            between = [o.component_id for o in near if o.type in VERTICAL_TYPES
                       and any(separation(e, members[o.member].corners) <= tol for e in ends)]
            add(c.component_id, "block_between_studs", "attachment", between)
        if c.type == "diagonal_brace":
            ends = _end_caps(m)
            req = [o.component_id for o in near if o.type != "diagonal_brace" and (
                overlaps(m.corners, members[o.member].corners, tol)
                or any(separation(e, members[o.member].corners) <= tol for e in ends))]
            add(c.component_id, "brace_let_in", "attachment", req)
    return rules


def check_acyclic(prereq: dict[str, list[str]], source: str) -> list[str]:
    """A build order (Kahn); a cycle is bad input naming the components in it."""
    indeg = {k: len(v) for k, v in prereq.items()}
    users: dict[str, list[str]] = {k: [] for k in prereq}
    for k, reqs in prereq.items():
        for r in reqs:
            users[r].append(k)
    ready = sorted(k for k, d in indeg.items() if d == 0)
    order: list[str] = []
    while ready:
        k = ready.pop(0)
        order.append(k)
        for u in users[k]:
            indeg[u] -= 1
            if indeg[u] == 0:
                ready.append(u)
    if len(order) < len(prereq):
        stuck = [k for k in prereq if indeg[k] > 0]
        node = stuck[0]
        path = [node]
        while True:
            node = next(r for r in prereq[node] if indeg[r] > 0)
            if node in path:
                cycle = path[path.index(node):] + [node]
                break
            path.append(node)
        raise BadInputError(source, "assembly rules form a cycle: " + " -> ".join(cycle))
    return order
