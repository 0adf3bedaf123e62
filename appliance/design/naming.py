"""Component ids and layer groups with the paper's naming semantics.

Left-to-right numbering, `window_N_...` / `door_N_...` per opening, `_layer_K` for plies and
side-by-side plates (1 = the lowest), trimmer `_1` the outer layer against the king stud.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.design.classify import FrameRoles
from appliance.design.members import Member


@dataclass
class Named:
    """One component: member index, ply within a stacked member, id, type, layer, opening."""

    member: int
    ply: int  # 0-based ply of a stacked (built-up) member
    component_id: str
    type: str
    group_id: str | None
    index: int
    opening: str | None


def _cx(m: Member) -> float:
    return float(m.corners[:, 0].mean())


def _cy(m: Member) -> float:
    return float(m.corners[:, 1].mean())


def _pieces(ks: list[int], members: list[Member]) -> list[list[int]]:
    """Split plates into runs along x (an interrupted plate) and sort each run bottom-up."""
    runs: list[list[int]] = []
    for k in sorted(ks, key=lambda k: members[k].corners[:, 0].min()):
        x0 = members[k].corners[:, 0].min()
        for run in runs:
            if any(x0 < members[r].corners[:, 0].max() - 0.01 and
                   members[r].corners[:, 0].min() < members[k].corners[:, 0].max() - 0.01
                   for r in run):
                run.append(k)
                break
        else:
            runs.append([k])
    for run in runs:
        run.sort(key=lambda k: _cy(members[k]))
    return runs


def _layered(base: str, ks: list[int], ctype: str, opening: str | None, out: list[Named],
             members: list[Member]) -> None:
    """Side-by-side layers and stacked plies of one member: `_layer_1`, `_layer_2`, ..."""
    parts = [(k, p) for k in ks for p in range(members[k].plies)]
    if len(parts) == 1:
        out.append(Named(ks[0], 0, base, ctype, None, 1, opening))
        return
    for i, (k, p) in enumerate(parts, start=1):
        out.append(Named(k, p, f"{base}_layer_{i}", ctype, base, i, opening))


def _plates(ks: list[int], members: list[Member], base: str, out: list[Named],
            raked: bool, frame_mid: float) -> None:
    runs = _pieces(ks, members)
    if raked and len(runs) == 2:
        for run, side in zip(runs, ("left", "right"), strict=True):
            _layered(f"{base}_{side}", run, base, None, out, members)
        return
    for r, run in enumerate(runs, start=1):
        _layered(base if len(runs) == 1 else f"{base}_{r}", run, base, None, out, members)


def name_components(members: list[Member], roles: FrameRoles) -> list[Named]:
    """Ids in output order: plates, studs, openings (left to right), braces."""
    out: list[Named] = []
    xs = np.concatenate([m.corners[:, 0] for m in members])
    mid = float((xs.min() + xs.max()) / 2)
    _plates(roles.bottom_plates, members, "bottom_plate", out, False, mid)
    raked = any(abs(members[k].angle) > 2 and abs(members[k].angle - 180) > 2
                for k in roles.top_plates)
    _plates(roles.top_plates, members, "top_plate", out, raked, mid)
    for i, k in enumerate(sorted(roles.studs, key=lambda k: (_cx(members[k]), _cy(members[k]))), 1):
        out.append(Named(k, 0, f"stud_{i}", "stud", None, 1, None))
    counts = {"window": 0, "door": 0}
    for op in sorted(roles.openings, key=lambda o: o.center_x):
        kind = "door" if op.is_door else "window"
        counts[kind] += 1
        name = f"{kind}_{counts[kind]}"
        verticals: list[tuple[float, Named]] = []
        if op.king_left is not None:
            verticals.append((_cx(members[op.king_left]),
                              Named(op.king_left, 0, f"{name}_king_stud_left", "king_stud", None, 1, name)))
        if op.king_right is not None:
            verticals.append((_cx(members[op.king_right]),
                              Named(op.king_right, 0, f"{name}_king_stud_right", "king_stud", None, 1, name)))
        for side, ks in (("left", op.trimmers_left), ("right", op.trimmers_right)):
            base = f"{name}_trimmer_{side}"
            for i, k in enumerate(ks, start=1):
                cid, group = (base, None) if len(ks) == 1 else (f"{base}_{i}", base)
                verticals.append((_cx(members[k]), Named(k, 0, cid, "trimmer", group, i, name)))
        out.extend(v for _, v in sorted(verticals, key=lambda t: t[0]))
        _layered(f"{name}_header", [op.header], "header", name, out, members)
        if op.sill is not None:
            _layered(f"{name}_sill_plate", [op.sill], "sill_plate", name, out, members)
        for part, ks in (("down", op.cripples_down), ("up", op.cripples_up)):
            for i, k in enumerate(ks, start=1):
                out.append(Named(k, 0, f"{name}_cripple_{part}_{i}", "cripple", None, 1, name))
    named = {n.member for n in out}
    leftovers = [k for k in range(len(members)) if k not in named and roles.types[k] == "cripple"]
    for i, k in enumerate(sorted(leftovers, key=lambda k: _cx(members[k])), start=1):
        out.append(Named(k, 0, f"cripple_{i}", "cripple", None, 1, None))
    sills = [k for k in range(len(members)) if k not in named and roles.types[k] == "sill_plate"]
    for i, k in enumerate(sorted(sills, key=lambda k: _cx(members[k])), start=1):
        _layered(f"sill_plate_{i}", [k], "sill_plate", None, out, members)
    blocks = sorted(roles.blocking, key=lambda k: (_cx(members[k]), _cy(members[k])))
    for i, k in enumerate(blocks, start=1):
        _layered(f"blocking_{i}", [k], "blocking", None, out, members)
    braces = sorted(roles.braces, key=lambda k: _cx(members[k]))
    if len(braces) == 1:
        out.append(Named(braces[0], 0, "diagonal_brace", "diagonal_brace", None, 1, None))
    elif len(braces) == 2:
        for k, side in zip(braces, ("left", "right"), strict=True):
            out.append(Named(k, 0, f"diagonal_brace_{side}", "diagonal_brace", None, 1, None))
    else:
        for i, k in enumerate(braces, start=1):
            out.append(Named(k, 0, f"diagonal_brace_{i}", "diagonal_brace", None, 1, None))
    return out
