"""Member reconstruction: pair parallel lines a lumber dimension apart, closed by end caps."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from appliance.design.geometry import ccw
from appliance.design.segments import Line


@dataclass
class Member:
    """A reconstructed member footprint (inches) before it is typed and named."""

    corners: np.ndarray  # (4, 2) counter-clockwise
    d: np.ndarray  # unit long direction
    width: float  # lumber dimension across the member, as drawn
    low: int  # index of the line on the low-offset side
    high: int
    span: tuple[float, float]  # extent along d (mean of both sides)
    handles: set[str] = field(default_factory=set)
    plies: int = 1
    ply_layers: list[str] = field(default_factory=list)
    ply_handles: list[set[str]] = field(default_factory=list)
    z_plies: list[tuple[float, float]] | None = None  # per ply, from a 3-D model (BTLx, IFC)
    depth_in: float | None = None  # lumber depth (z extent) once sized
    lumber: str | None = None  # the size that set depth_in ("2x4", "38x89", "model")
    lumber_source: str = ""  # command_line | site_config | drawing_label | drawing_note | ...

    @property
    def length(self) -> float:
        return self.span[1] - self.span[0]

    @property
    def angle(self) -> float:
        """Direction of the long axis in degrees, [0, 180)."""
        return float(np.degrees(np.arctan2(self.d[1], self.d[0])) % 180.0)


def _caps(a: Line, b: Line, cross: list[Line], tol: float) -> list[tuple[float, float, float]]:
    """Drawn lines that join a and b within their extents: (mean u, u on a, u on b)."""
    if not cross:
        return []
    dd = np.array([c.d for c in cross])
    nn = np.array([c.n for c in cross])
    off = np.array([c.offset for c in cross])
    c_u0 = np.array([c.u0 for c in cross])
    c_u1 = np.array([c.u1 for c in cross])
    out = []
    for side in (a, b):
        # point on side: side.d * u + side.n * side.offset; on cross line c: x . c.n = c.offset
        den = nn @ side.d
        base = nn @ (side.n * side.offset)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (off - base) / den
        pts = side.d[None, :] * u[:, None] + (side.n * side.offset)[None, :]
        along = np.einsum("ij,ij->i", pts, dd)
        ok = (np.abs(den) > 1e-6) & (u >= side.u0 - tol) & (u <= side.u1 + tol)
        ok &= (along >= c_u0 - tol) & (along <= c_u1 + tol)
        out.append((u, ok))
    (ua, oka), (ub, okb) = out
    good = np.nonzero(oka & okb)[0]
    return [((ua[k] + ub[k]) / 2, float(ua[k]), float(ub[k])) for k in good]


def _end(caps: list[tuple[float, float, float]], near: float) -> tuple[float, float, float]:
    """The mean of the caps within ``near`` of the first one (an end drawn twice, a little
    apart, is one end)."""
    group = [c for c in caps if abs(c[0] - caps[0][0]) <= near]
    if len(group) == 1:
        return caps[0]
    n = len(group)
    return (sum(c[0] for c in group) / n, sum(c[1] for c in group) / n,
            sum(c[2] for c in group) / n)


def pair_members(lines: list[Line], dims: tuple[float, ...], tol: float,
                 cap_merge: float = 0.0) -> list[Member]:
    """Every closed lumber rectangle / parallelogram / cut quadrilateral in the drawing.

    Caps within ``cap_merge`` of a member's end are one end drawn twice (their mean)."""
    by_group: dict[int, list[int]] = {}
    for i, line in enumerate(lines):
        by_group.setdefault(line.group, []).append(i)
    dims_arr = np.array(dims)
    max_dim = float(dims_arr.max()) + tol
    candidates: list[Member] = []
    for group, idx in by_group.items():
        idx.sort(key=lambda i: lines[i].offset)
        cross = [ln for ln in lines if ln.group != group]
        offs = [lines[i].offset for i in idx]
        for p, i in enumerate(idx):
            a = lines[i]
            for q in range(p + 1, len(idx)):
                b = lines[idx[q]]
                w = b.offset - a.offset
                if w > max_dim:
                    break
                if np.min(np.abs(dims_arr - w)) > tol:
                    continue
                lo, hi = max(a.u0, b.u0), min(a.u1, b.u1)
                if hi - lo <= 2 * tol:
                    continue
                if any(offs[r] > a.offset + tol and offs[r] < b.offset - tol
                       and min(lines[idx[r]].u1, hi) - max(lines[idx[r]].u0, lo) > tol
                       for r in range(p + 1, q)):
                    continue  # another parallel edge inside: not one member
                caps = _caps(a, b, cross, tol)
                if len(caps) < 2:
                    continue
                caps.sort()
                (m0, ua0, ub0), (m1, ua1, ub1) = _end(caps, cap_merge), _end(caps[::-1], cap_merge)
                if m1 - m0 <= 2 * tol:
                    continue
                corners = np.array([a.point(ua0), b.point(ub0), b.point(ub1), a.point(ua1)])
                member = Member(ccw(corners), a.d.copy(), float(w), i, idx[q], (m0, m1))
                member.handles = a.handles_within(min(ua0, ua1), max(ua0, ua1), tol) | \
                    b.handles_within(min(ub0, ub1), max(ub0, ub1), tol)
                candidates.append(member)
    return _drop_gaps(candidates, tol)


def _drop_gaps(cands: list[Member], tol: float) -> list[Member]:
    """A wide candidate whose both long sides are thin members' sides is an empty bay."""
    thin = [m for m in cands if m.width <= 1.5 + tol]
    by_side: dict[tuple[int, str], list[Member]] = {}
    for m in thin:
        by_side.setdefault((m.low, "low"), []).append(m)
        by_side.setdefault((m.high, "high"), []).append(m)

    def covered(line: int, outside: str, m: Member) -> bool:
        total = 0.0
        for t in by_side.get((line, outside), []):
            total += max(0.0, min(t.span[1], m.span[1]) - max(t.span[0], m.span[0]))
        return total >= 0.8 * m.length

    out = []
    for m in cands:
        if m.width > 1.5 + tol and covered(m.low, "high", m) and covered(m.high, "low", m):
            continue
        out.append(m)
    return out
