"""3-D parts (BTLx, IFC) -> members: lay the wall plane on the table, footprints and z.

The wall plane is the plane that holds every part's long axis. Seen from the side the
camera will see (the elevation's x to the right, up the wall's up), each part's footprint
is its extent across the plane and its z range its extent along the normal, measured from
the face that lies on the table. Parts with the same footprint are the plies of one
built-up member, stacked in z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.design import checks, plies
from appliance.design.audit import Audit
from appliance.design.classify import orientation
from appliance.design.formats.source import Source
from appliance.design.geometry import ccw, overlaps, same_polygon
from appliance.design.lumber import Lumber, name_of
from appliance.design.members import Member
from appliance.design.orient import normalise
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError

MAX_WALL_DEPTH_IN = 16.0  # thicker than any framed wall: parts beyond are not in the wall


@dataclass
class Part:
    """One timber part: an oriented box (inches, model frame)."""

    part_id: str
    origin: np.ndarray  # a corner of the box
    axes: np.ndarray  # (3, 3) rows: the box's edge vectors from origin (full lengths)


def _wall_frame(parts: list[Part]) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """(right, up, normal toward the camera) of the wall plane, and how it was chosen."""
    longs = []
    for p in parts:
        k = int(np.argmax(np.linalg.norm(p.axes, axis=1)))
        longs.append(p.axes[k] / np.linalg.norm(p.axes[k]))
    m = sum(np.outer(d, d) for d in longs)
    vals, vecs = np.linalg.eigh(m)
    n = vecs[:, 0]
    if vals[1] < 1e-6 * max(vals[2], 1e-12):  # all parts parallel: the thinnest spread
        pts = np.concatenate([_corners(p) for p in parts])
        vals, vecs = np.linalg.eigh(np.cov((pts - pts.mean(axis=0)).T))
        n = vecs[:, 0]
    world_z, world_y, world_x = np.eye(3)[2], np.eye(3)[1], np.eye(3)[0]
    standing = abs(float(n @ world_z)) < 0.9
    ref = world_z if standing else world_y
    up = ref - (ref @ n) * n
    up /= np.linalg.norm(up)
    right = np.cross(up, n)
    toward = world_x if abs(float(right @ world_x)) > 0.1 else world_y
    if right @ toward < 0:
        n, right = -n, -right
    how = ("standing wall: up the model's z axis" if standing else
           "wall lying flat: the model's y axis up the elevation")
    return right, up, n, how


def _corners(p: Part) -> np.ndarray:
    a, b, c = p.axes
    return np.array([p.origin + i * a + j * b + k * c for i in (0, 1) for j in (0, 1)
                     for k in (0, 1)])


def _footprint(p: Part, right: np.ndarray, up: np.ndarray, n: np.ndarray, source: str
               ) -> tuple[np.ndarray, tuple[float, float]]:
    """(4 footprint corners in the elevation, (w0, w1) along the normal) of one part."""
    lengths = np.linalg.norm(p.axes, axis=1)
    along = np.abs(p.axes @ n) / np.maximum(lengths, 1e-12)
    k = int(np.argmax(along))
    if along[k] < 0.995:
        raise BadInputError(source, f"part {p.part_id}: not in the wall plane (no side of it "
                                    f"faces the table; tilted {np.degrees(np.arccos(min(along[k], 1))):.1f} deg)")
    a, b = (p.axes[i] for i in range(3) if i != k)
    base = p.origin
    quad = np.array([base, base + a, base + a + b, base + b])
    uv = np.stack([quad @ right, quad @ up], axis=1)
    w = sorted(float(x) for x in ((base @ n), (base + p.axes[k]) @ n))
    return ccw(uv), (w[0], w[1])


def _member(uv: np.ndarray, part_id: str) -> Member:
    e1, e2 = uv[1] - uv[0], uv[3] - uv[0]
    long_, short = (e1, e2) if np.linalg.norm(e1) >= np.linalg.norm(e2) else (e2, e1)
    d = long_ / np.linalg.norm(long_)
    if d[0] < -1e-9 or (abs(d[0]) <= 1e-9 and d[1] < 0):
        d = -d
    along = uv @ d
    m = Member(uv, d, float(np.linalg.norm(short)), -1, -1, (float(along.min()), float(along.max())))
    m.handles = {part_id}
    return m


def lumber_of(members: list[Member]) -> Lumber | None:
    """The most common (thickness, depth) of single-ply members, named as lumber."""
    sizes: dict[tuple[float, float], int] = {}
    for m in members:
        if m.plies == 1 and m.depth_in:
            key = (round(m.width, 2), round(m.depth_in, 2))
            sizes[key] = sizes.get(key, 0) + 1
    if not sizes:
        return None
    (t, d), _ = max(sizes.items(), key=lambda kv: kv[1])
    return Lumber(name_of(t, d), t, d)


def _clip(poly: np.ndarray, y: float, keep_above: bool) -> np.ndarray:
    """The part of a convex polygon above (or below) the horizontal line at y."""
    out = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        p_in = p[1] >= y if keep_above else p[1] <= y
        q_in = q[1] >= y if keep_above else q[1] <= y
        if p_in:
            out.append(p)
        if p_in != q_in:
            t = (y - p[1]) / (q[1] - p[1])
            out.append(p + t * (q - p))
    return np.array(out)


def _cut_braces(members: list[Member], audit: Audit) -> None:
    """A brace's blank runs past the plates it is cut against (the cuts are processings, not
    parts): trim it at the faces of the horizontals it runs into, as a drawing shows it."""
    horizontals = [m for m in members if orientation(m) == "h"]
    cut = []
    for m in members:
        if orientation(m) != "a":
            continue
        poly, cy = m.corners, float(m.corners[:, 1].mean())
        for h in horizontals:
            if not overlaps(poly, h.corners, 0.01):
                continue
            lo, hi = float(h.corners[:, 1].min()), float(h.corners[:, 1].max())
            poly = _clip(poly, hi, True) if (lo + hi) / 2 < cy else _clip(poly, lo, False)
        if len(poly) == 4 and not np.allclose(poly, m.corners):
            m.corners = ccw(poly)
            along = poly @ m.d
            m.span = (float(along.min()), float(along.max()))
            cut.append(m)
    if cut:
        audit.add("WALL_PLANE", f"{len(cut)} brace blank(s) trimmed at the plates they end against",
                  sorted(h for m in cut for h in m.handles))


def parts_to_source(parts: list[Part], path: str, name: str, units_note: str,
                    settings: DesignSettings, audit: Audit) -> Source:
    """The members of a 3-D wall, laid on the table, in the design frame."""
    if not parts:
        raise BadInputError(path, "no parts: the file holds no timber members")
    right, up, n, how = _wall_frame(parts)
    feet = [_footprint(p, right, up, n, path) for p in parts]
    w_lo = min(w[0] for _, w in feet)
    w_mid = float(np.median([(w[0] + w[1]) / 2 for _, w in feet]))
    far = max(range(len(parts)), key=lambda i: abs((feet[i][1][0] + feet[i][1][1]) / 2 - w_mid))
    if max(w[1] for _, w in feet) - w_lo > MAX_WALL_DEPTH_IN:
        raise BadInputError(path, f"part {parts[far].part_id}: outside the wall (it stands "
                                  f"{abs((feet[far][1][0] + feet[far][1][1]) / 2 - w_mid):.1f} in "
                                  "off the wall plane)")
    audit.add("WALL_PLANE", f"{len(parts)} parts; {how}; z measured from the face toward "
              "the table")
    members: list[Member] = []
    tol, cell = settings.tolerance_in, 1.0
    grid: dict[tuple[int, int], list[Member]] = {}
    for p, (uv, (w0, w1)) in zip(parts, feet, strict=True):
        z = (round(w0 - w_lo, 6), round(w1 - w_lo, 6))
        cx, cy = (int(np.floor(v / cell)) for v in uv.mean(axis=0))
        near = [m for i in (-1, 0, 1) for j in (-1, 0, 1) for m in grid.get((cx + i, cy + j), [])]
        hit = next((m for m in near if same_polygon(m.corners, uv, settings.ply_tolerance_in)),
                   None)
        if hit is None:
            m = _member(uv, p.part_id)
            m.z_plies, m.depth_in, m.ply_handles = [z], z[1] - z[0], [{p.part_id}]
            members.append(m)
            grid.setdefault((cx, cy), []).append(m)
            continue
        assert hit.z_plies is not None
        clash = next((i for i, q in enumerate(hit.z_plies) if min(q[1], z[1]) - max(q[0], z[0]) > tol),
                     None)
        if clash is not None:
            other = sorted(hit.ply_handles[clash])[0]
            raise BadInputError(path, f"parts {other} and {p.part_id} occupy the same space "
                                      "(the same member twice)")
        plies.refuse_stacked(hit, [sorted(hit.handles)[0], p.part_id], path)
        hit.z_plies.append(z)
        hit.ply_handles.append({p.part_id})
        hit.handles.add(p.part_id)
        hit.plies += 1
    for m in members:
        if m.plies > 1:
            zs = m.z_plies or []
            order = sorted(range(m.plies), key=lambda i: zs[i][0])
            m.z_plies = [zs[i] for i in order]
            m.ply_handles = [m.ply_handles[i] for i in order]
            audit.add("PLY_OUTLINES", f"{m.plies} parts with one footprint: plies stacked in z",
                      sorted(m.handles))
    lin, what, _ = normalise(members, False)
    if what:
        for m in members:
            m.corners = ccw(m.corners @ lin.T)
            m.d = lin @ m.d
            if m.d[0] < -1e-9 or (abs(m.d[0]) <= 1e-9 and m.d[1] < 0):
                m.d = -m.d
            along = m.corners @ m.d
            m.span = (float(along.min()), float(along.max()))
        audit.add("ROTATED", what.replace("drawn", "modelled"))
    kept = checks.largest_cluster(members, tol)
    if len(kept) < len(members):
        keep = {id(m) for m in kept}
        lost = sorted(h for m in members if id(m) not in keep for h in m.handles)
        raise BadInputError(path, f"part {lost[0]}: outside the wall (touches no other member"
                                  f"{f'; {len(lost) - 1} more like it' if len(lost) > 1 else ''})")
    _cut_braces(members, audit)
    checks.no_overlaps(members, path, tol)
    origin = np.concatenate([m.corners for m in members]).min(axis=0)
    for m in members:
        m.corners = m.corners - origin
    audit.add("UNITS", units_note)
    return Source(path, name, members, units_note=units_note, solid=True,
                  wall_lumber=lumber_of(members))
