"""Scene geometry as primitives: prisms, oriented boxes, the table, floor, markers and members."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from appliance.design.model import Component, Design
from appliance.sim.render.placement import Placed
from appliance.sim.render.raster import Prim
from appliance.workcell import Workcell

INCH = 0.0254
Z = np.array([0.0, 0.0, 1.0])
T_FLAT, W_FLAT = 1.5 * INCH, 5.5 * INCH  # a 2x6 lying flat


def _unit(v: np.ndarray) -> np.ndarray:
    x, y, z = (float(c) for c in v)
    return np.asarray(v, float) / (math.sqrt(x * x + y * y + z * z) + 1e-12)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross is slow for single vectors)."""
    a0, a1, a2 = (float(c) for c in a)
    b0, b1, b2 = (float(c) for c in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def prism(footprint: np.ndarray, z0: float, z1: float, top: str, side: str,
          params: dict[str, Any], side_params: dict[str, Any] | None = None,
          end: str | None = None, long_axis: np.ndarray | None = None,
          component: str | None = None) -> list[Prim]:
    """A vertical prism over a convex footprint: top face and side walls (no bottom)."""
    fp = np.asarray(footprint, dtype=float)
    if _signed_area(fp) < 0:
        fp = fp[::-1]
    n = len(fp)
    axis = _unit(np.asarray(long_axis, float)) if long_axis is not None else _unit(
        np.array([fp[1, 0] - fp[0, 0], fp[1, 1] - fp[0, 1], 0.0]))
    perp = _cross(Z, axis)
    top_v = np.c_[fp, np.full(n, z1)]
    origin = top_v[0]
    prims = [Prim("poly", top, verts=top_v, normal=Z.copy(), uv_origin=origin, uv_u=axis,
                  uv_v=perp, params=params, component=component, top=True)]
    for i in range(n):
        a, b = fp[i], fp[(i + 1) % n]
        edge = np.array([b[0] - a[0], b[1] - a[1], 0.0])
        length = math.hypot(edge[0], edge[1])
        if length < 1e-6:
            continue
        normal = _unit(_cross(edge, Z))
        verts = np.array([[a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]])
        along = abs(float(_unit(edge) @ axis)) > 0.7
        mat = side if (along or end is None) else end
        prims.append(Prim("poly", mat, verts=verts, normal=normal, uv_origin=verts[0],
                          uv_u=_unit(edge), uv_v=Z.copy(), params=side_params or params,
                          component=component))
    return prims


def box(center: np.ndarray, axes: np.ndarray, material: str, params: dict[str, Any],
        component: str | None = None, caster: bool = True) -> list[Prim]:
    """An oriented box: ``axes`` columns are half-extent vectors (world); all six faces."""
    c = np.asarray(center, float)
    A = np.asarray(axes, float)
    cols = [A[:, k].copy() for k in range(3)]
    units = [_unit(col) for col in cols]
    prims = []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        ai, aj = cols[i], cols[j]
        for s in (-1.0, 1.0):
            fc = c + s * cols[k]
            verts = np.array([fc - ai - aj, fc + ai - aj, fc + ai + aj, fc - ai + aj])
            prims.append(Prim("poly", material, verts=verts, normal=units[k] * s, uv_origin=verts[0],
                              uv_u=units[i], uv_v=units[j], params=params,
                              component=component, caster=caster))
    return prims


def ellipsoid(center: np.ndarray, axes: np.ndarray, material: str, params: dict[str, Any],
              caster: bool = True) -> Prim:
    """An ellipsoid; ``axes`` columns are its semi-axis vectors (world)."""
    return Prim("ellipsoid", material, center=np.asarray(center, float),
                axes=np.asarray(axes, float), params=params, caster=caster)


def frame_axes(direction: np.ndarray, up_hint: np.ndarray = Z) -> np.ndarray:
    """Three orthonormal columns: ``direction`` first, the second as horizontal as possible."""
    d = _unit(np.asarray(direction, float))
    side = _cross(up_hint, d)
    if math.sqrt(float(side @ side)) < 1e-6:
        side = _cross(np.array([0.0, 1.0, 0.0]), d)
    side = _unit(side)
    return np.stack([d, side, _cross(d, side)], axis=1)


def _signed_area(p: np.ndarray) -> float:
    return 0.5 * float(np.dot(p[:, 0], np.roll(p[:, 1], -1)) - np.dot(p[:, 1], np.roll(p[:, 0], -1)))


def member_prims(comp: Component, rng: np.random.Generator, tone: float,
                 placed: Placed | None = None) -> list[Prim]:
    """One framing member as a box extruded from its footprint over its z range (metres),
    lying where ``placed`` says (default: exactly on its design footprint)."""
    corners = np.asarray(comp.geometry.corners if placed is None else placed.corners, float) * INCH
    z0, z1 = (v * INCH for v in comp.geometry.z_range)
    if comp.type == "diagonal_brace":
        z1 += 0.001  # let-in brace: drawn flush but above the studs it crosses
    if placed is None:
        ang = np.radians(comp.geometry.orientation_deg)
        axis = np.array([np.cos(ang), np.sin(ang), 0.0])
    else:
        axis = np.array([placed.axis[0], placed.axis[1], 0.0])
    params = wood_params(rng, tone)
    params["width"] = comp.geometry.width * INCH * (1.0 if placed is None else placed.width_scale)
    if placed is not None and placed.bow_in:
        return _bowed(corners, axis, z0, z1, params, placed.bow_in * INCH, comp.component_id)
    return prism(corners, z0, z1, "wood", "wood", params, end="endgrain", long_axis=axis,
                 component=comp.component_id)


def _bowed(corners: np.ndarray, axis: np.ndarray, z0: float, z1: float, params: dict[str, Any],
           bow: float, component: str, pieces: int = 4) -> list[Prim]:
    """A member bowed sideways by ``bow`` (m) at mid-length, as ``pieces`` straight prisms."""
    u = axis[:2]
    v = np.array([-u[1], u[0]])
    t = corners @ u
    s = corners @ v
    t0, t1, s0, s1 = float(t.min()), float(t.max()), float(s.min()), float(s.max())
    knots = np.linspace(t0, t1, pieces + 1)
    lateral = bow * (1.0 - ((2 * knots - t0 - t1) / (t1 - t0)) ** 2)
    prims: list[Prim] = []
    for k in range(pieces):
        a, b = knots[k], knots[k + 1]
        la, lb = lateral[k], lateral[k + 1]
        fp = np.array([a * u + (s0 + la) * v, b * u + (s0 + lb) * v, b * u + (s1 + lb) * v,
                       a * u + (s1 + la) * v])
        prims += prism(fp, z0, z1, "wood", "wood", params, end="endgrain", long_axis=axis,
                       component=component)
    return prims


def wood_params(rng: np.random.Generator, tone: float) -> dict[str, Any]:
    """Per-board look: tile variant, grain offset, tint and brightness."""
    base = np.array([1.0, 1.0, 1.0]) + tone * np.array([-0.06, -0.14, -0.22])
    tint = base * rng.normal(1.0, 0.035, 3).clip(0.9, 1.1) * rng.uniform(0.86, 1.08)
    return {"variant": int(rng.integers(0, 6)), "offset": (float(rng.uniform(0, 2048)),
            float(rng.uniform(0, 20))), "tint": tint, "spec": 0.05}


def environment(workcell: Workcell, setting: str, table_kind: str, rng: np.random.Generator,
                tarp_color: np.ndarray) -> list[Prim]:
    """Floor, table (top at z = 0) and the calibration markers."""
    t = workcell.table
    h = t.height_m if setting == "indoor" else min(t.height_m, float(rng.uniform(0.15, 0.5)))
    floor_mat = "concrete" if setting == "indoor" else "tarp"
    fp = {"variant": int(rng.integers(0, 4)), "offset": (float(rng.uniform(0, 1024)),
          float(rng.uniform(0, 1024))), "tint": rng.uniform(0.92, 1.06, 3), "spec": 0.03}
    if setting == "outdoor":
        fp["tint"] = tarp_color * rng.uniform(0.9, 1.0)
        fp["spec"] = 0.35
    S = 15.0
    floor = Prim("poly", floor_mat, verts=np.array([[-S, -S, -h], [S, -S, -h], [S, S, -h], [-S, S, -h]]),
                 normal=Z.copy(), uv_origin=np.array([-S, -S, -h]), uv_u=np.array([1.0, 0, 0]),
                 uv_v=np.array([0, 1.0, 0]), params=fp, caster=False)
    tp: dict[str, Any] = {"variant": int(rng.integers(0, 4)), "offset": (float(rng.uniform(0, 900)),
                          float(rng.uniform(0, 500))), "tint": rng.uniform(0.9, 1.08, 3), "spec": 0.05}
    if table_kind == "steel":
        tp["spec"] = 0.25
    if table_kind == "tarp":
        tp["tint"] = tarp_color
        tp["spec"] = 0.35
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    top = prism(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), -0.06, 0.0, table_kind,
                "steel" if table_kind == "steel" else "paint",
                tp, side_params={"variant": 0, "offset": (0.0, 0.0), "tint": np.array([0.3, 0.3, 0.32])})
    prims = [floor] + top
    cells = 8  # marker tile: 6 cells (4x4 + border) + a one-cell quiet zone each side
    for m in workcell.markers:
        from appliance.sim.render.textures import marker_cells

        cells = marker_cells(workcell.aruco_dictionary_id()) + 2
        side = workcell.marker_size_m * cells / (cells - 2)
        cx, cy = m.center
        hs = side / 2
        verts = np.array([[cx - hs, cy - hs, 0.0008], [cx + hs, cy - hs, 0.0008],
                          [cx + hs, cy + hs, 0.0008], [cx - hs, cy + hs, 0.0008]])
        prims.append(Prim("poly", "marker", verts=verts, normal=Z.copy(),
                          uv_origin=np.array([cx - hs, cy + hs, 0.0]), uv_u=np.array([1.0, 0, 0]),
                          uv_v=np.array([0, -1.0, 0]),
                          params={"id": m.id, "dict": workcell.aruco_dictionary_id(),
                                  "texel": side / (cells * 12), "spec": 0.1}, caster=False))
    return prims


def design_prims(design: Design, installed: set[str], rng: np.random.Generator,
                 tone: float, placement: dict[str, Placed] | None = None) -> list[Prim]:
    """The installed members of the design, where the crew laid them."""
    out: list[Prim] = []
    placement = placement or {}
    for comp in design.components:
        placed = placement.get(comp.component_id)
        prims = member_prims(comp, rng, tone, placed)  # every member: stable per-board looks
        if comp.component_id in installed:
            out.extend(prims)
    return out


def rect_corners(cx: float, cy: float, length: float, width: float, ang: float) -> np.ndarray:
    """The four corners of a length x width rectangle centred at (cx, cy), turned by ang."""
    u = np.array([np.cos(ang), np.sin(ang)])
    v = np.array([-u[1], u[0]])
    c = np.array([cx, cy])
    hl, hw = length / 2, width / 2
    return np.array([c - hl * u - hw * v, c + hl * u - hw * v, c + hl * u + hw * v, c - hl * u + hw * v])


def loose_board(cx: float, cy: float, z0: float, length: float, ang: float, rng: np.random.Generator,
           tone: float, on_edge: bool = False) -> list[Prim]:
    """A loose 2x6 lying flat (or on edge) on a surface at z0."""
    width, height = (T_FLAT, W_FLAT) if on_edge else (W_FLAT, T_FLAT)
    params = wood_params(rng, tone + rng.normal(0, 0.2))
    params["width"] = width
    fp = rect_corners(cx, cy, length, width, ang)
    return prism(fp, z0, z0 + height, "wood", "wood", params, end="endgrain",
                 long_axis=np.r_[np.cos(ang), np.sin(ang), 0.0])


def marker_cover(workcell: Workcell, marker_id: int, share: float, kind: str,
                 rng: np.random.Generator) -> list[Prim]:
    """A rag, an offcut or a glove lying over ``share`` of a marker's side."""
    marker = next((m for m in workcell.markers if m.id == marker_id), None)
    if marker is None:
        raise ValueError(f"marker cover: the workcell has no marker {marker_id}")
    side = workcell.marker_size_m
    phi = rng.uniform(0, 2 * math.pi)
    d = np.array([math.cos(phi), math.sin(phi)])
    mc = np.asarray(marker.center, float)
    if kind == "glove":
        c = mc + d * (0.5 - share) * side + d * 0.06
        return [ellipsoid(np.r_[c, 0.02], np.diag([0.09, 0.05, 0.02]) @ _rz(phi), "paint",
                          {"variant": 1, "offset": (0.0, 0.0), "spec": 0.1,
                           "tint": np.array(rng.choice([(0.85, 0.75, 0.2), (0.3, 0.3, 0.32),
                                                        (0.9, 0.9, 0.85)]))})]
    if kind == "board":
        length = rng.uniform(0.3, 0.6)
        c = mc + d * ((0.5 - share) * side + 0.07)
        return loose_board(float(c[0]), float(c[1]), 0.0, length, phi + math.pi / 2, rng, 0.0)
    size = rng.uniform(1.0, 1.6) * side
    c = mc + d * ((0.5 - share) * side + size / 2)
    turn = phi + rng.normal(0, 0.3)
    u = np.array([math.cos(turn), math.sin(turn)]) * size / 2
    w = np.array([-u[1], u[0]])
    fp = np.array([c - u - w, c + u - w, c + u + w, c - u + w])
    tint = np.array(rng.choice([(0.7, 0.15, 0.1), (0.2, 0.3, 0.6), (0.85, 0.85, 0.8),
                                (0.35, 0.33, 0.3)]))
    return prism(fp, 0.0, float(rng.uniform(0.004, 0.012)), "paint", "paint",
                 {"variant": 2, "offset": (0.0, 0.0), "tint": tint, "spec": 0.05})


def _rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                     [0.0, 0.0, 1.0]])
