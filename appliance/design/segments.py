"""Segments to maximal collinear lines: pieces split at crossings are merged back."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ANGLE_TOL_DEG = 0.05


@dataclass
class Line:
    """A maximal straight run of drawn segments: direction, offset and extent along it."""

    group: int  # index of its direction group
    d: np.ndarray  # unit direction
    n: np.ndarray  # unit normal (d rotated +90 degrees)
    offset: float  # signed distance along n from the origin
    u0: float
    u1: float
    pieces: list[tuple[float, float, str, str]] = field(default_factory=list)  # u0, u1, handle, layer

    def point(self, u: float) -> np.ndarray:
        """The point at parameter u along the line."""
        return self.d * u + self.n * self.offset

    def handles_within(self, a: float, b: float, tol: float) -> set[str]:
        """Handles of the drawn pieces that overlap [a, b]."""
        return {h for p0, p1, h, _ in self.pieces if min(p1, b) - max(p0, a) > tol}

    def layer_coverage(self, a: float, b: float) -> dict[str, float]:
        """Length of [a, b] covered by the pieces of each drawing layer."""
        spans: dict[str, list[tuple[float, float]]] = {}
        for p0, p1, _, layer in self.pieces:
            lo, hi = max(p0, a), min(p1, b)
            if hi > lo:
                spans.setdefault(layer, []).append((lo, hi))
        out = {}
        for layer, items in spans.items():
            items.sort()
            total, cur0, cur1 = 0.0, items[0][0], items[0][1]
            for lo, hi in items[1:]:
                if lo > cur1:
                    total += cur1 - cur0
                    cur0, cur1 = lo, hi
                else:
                    cur1 = max(cur1, hi)
            out[layer] = total + cur1 - cur0
        return out


def direction_groups(angles: np.ndarray, tol_deg: float = ANGLE_TOL_DEG) -> np.ndarray:
    """Cluster undirected angles (degrees in [0, 180)) into groups; returns group per angle."""
    order = np.argsort(angles)
    groups = np.empty(len(angles), dtype=int)
    g = -1
    prev = None
    for idx in order:
        a = angles[idx]
        if prev is None or a - prev > tol_deg:
            g += 1
        groups[idx] = g
        prev = a
    # angles near 180 belong with angles near 0
    if len(angles) and g > 0:
        first, last = groups[order[0]], groups[order[-1]]
        if angles[order[0]] + 180.0 - angles[order[-1]] <= tol_deg:
            groups[groups == last] = first
    return groups


def merge_lines(starts: np.ndarray, ends: np.ndarray, handles: list[str], tol: float,
                layers: list[str] | None = None) -> list[Line]:
    """Merge collinear, overlapping or touching segments (offset and gap within tol)."""
    if len(starts) == 0:
        return []
    tags = list(zip(handles, layers or [""] * len(handles), strict=True))
    v = ends - starts
    angles = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 180.0
    groups = direction_groups(angles)
    lines: list[Line] = []
    for g in np.unique(groups):
        idx = np.nonzero(groups == g)[0]
        # mean direction (sign-aligned doubled-angle average)
        theta = np.radians(angles[idx])
        ref = theta[0]
        theta = np.where(theta - ref > np.pi / 2, theta - np.pi, theta)
        theta = np.where(ref - theta > np.pi / 2, theta + np.pi, theta)
        t = float(np.mean(theta))
        d = np.array([np.cos(t), np.sin(t)])
        n = np.array([-d[1], d[0]])
        offs = 0.5 * (starts[idx] @ n + ends[idx] @ n)
        ua, ub = starts[idx] @ d, ends[idx] @ d
        lo, hi = np.minimum(ua, ub), np.maximum(ua, ub)
        order = np.argsort(offs)
        cluster: list[int] = []
        last_off = None
        for k in order:
            if last_off is not None and offs[k] - last_off > tol:
                lines.extend(_merge_cluster(cluster, offs, lo, hi, idx, tags, d, n, tol))
                cluster = []
            cluster.append(k)
            last_off = offs[k]
        lines.extend(_merge_cluster(cluster, offs, lo, hi, idx, tags, d, n, tol))
    _renumber_groups(lines)
    return lines


def _group_key(d: np.ndarray) -> float:
    return round(float(np.degrees(np.arctan2(d[1], d[0])) % 180.0), 3)


def _renumber_groups(lines: list[Line]) -> None:
    keys: dict[float, int] = {}
    for line in lines:
        key = _group_key(line.d)
        line.group = keys.setdefault(key, len(keys))


def _merge_cluster(cluster, offs, lo, hi, idx, tags, d, n, tol) -> list[Line]:
    if not cluster:
        return []
    off = float(np.mean(offs[cluster]))
    items = sorted(cluster, key=lambda k: lo[k])
    out: list[Line] = []
    cur: Line | None = None
    for k in items:
        h, layer = tags[idx[k]]
        if cur is not None and lo[k] <= cur.u1 + tol:
            cur.u1 = max(cur.u1, float(hi[k]))
            cur.pieces.append((float(lo[k]), float(hi[k]), h, layer))
        else:
            cur = Line(0, d, n, off, float(lo[k]), float(hi[k]), [(float(lo[k]), float(hi[k]), h, layer)])
            out.append(cur)
    return out
