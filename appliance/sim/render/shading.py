"""Deferred shading: per-pixel albedo from texture tiles, lamps or sun with shadow maps."""

from __future__ import annotations

from dataclasses import dataclass
from types import EllipsisType

import cv2
import numpy as np

from appliance.sim.render import textures
from appliance.sim.render.raster import Prim, Raster, View  # noqa: F401


def sample(tile: np.ndarray, tu: np.ndarray, tv: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping texture lookup at texel coordinates: (h, w) maps -> (h, w, 3), (n,) -> (n, 3)."""
    if tu.ndim == 2:
        return cv2.remap(tile, tu, tv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    n = tu.shape[0]
    w = 1024
    rows = (n + w - 1) // w
    mu = np.zeros(rows * w, np.float32)
    mv = np.zeros(rows * w, np.float32)
    mu[:n], mv[:n] = tu, tv
    out = cv2.remap(tile, mu.reshape(rows, w), mv.reshape(rows, w), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1, 3)[:n]


def _tile(prim: Prim) -> np.ndarray:
    p = prim.params
    m = prim.material
    if m == "marker":
        return textures.marker(int(p["dict"]), int(p["id"]))
    fn = getattr(textures, m)
    return fn(int(p.get("variant", 0)) % textures.VARIANTS)


Planes = tuple[np.ndarray, np.ndarray, np.ndarray]


def transform(pts: Planes, R: np.ndarray, t: np.ndarray | None = None) -> Planes:
    """Apply x -> R x + t to points given as three float32 planes (x, y, z)."""
    R = np.asarray(R, np.float32)
    x, y, z = pts
    out = []
    for i in range(3):
        o = R[i, 0] * x
        o += R[i, 1] * y
        o += R[i, 2] * z
        if t is not None:
            o += np.float32(t[i])
        out.append(o)
    return out[0], out[1], out[2]


def _plane_coord(world: Planes, axis: np.ndarray, origin: np.ndarray, scale: float,
                 offset: float, sel: EllipsisType | np.ndarray) -> np.ndarray:
    """(P - origin) . axis / scale + offset for the world points selected by ``sel`` (float32)."""
    k = np.asarray(axis, np.float64) / scale
    out = np.float32(k[0]) * world[0][sel]
    out += np.float32(k[1]) * world[1][sel]
    out += np.float32(k[2]) * world[2][sel]
    out += np.float32(offset - float(np.dot(origin, k)))
    return out


def albedo(raster: Raster, prims: list[Prim], world: Planes, start: int = 0,
           base: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel albedo (H, W, 3) and specular strength (H, W) for the visible primitives.

    With ``base`` (albedo, spec of a cached static layer whose ids are below ``start``) only
    primitives from ``start`` on are shaded, on top of a copy of it.
    """
    h, w = raster.ids.shape
    if base is None:
        out = np.zeros((h, w, 3), np.float32)
        spec = np.zeros((h, w), np.float32)
    else:
        out, spec = base[0].copy(), base[1].copy()
    for pid, (r0, r1, c0, c1) in raster.bboxes.items():
        if pid < start:
            continue
        prim = prims[pid]
        m = raster.ids[r0:r1, c0:c1] == pid
        count = int(np.count_nonzero(m))
        if count == 0:
            continue
        p = prim.params
        dense = count > 0.5 * m.size
        if prim.kind == "poly":
            box = np.s_[r0:r1, c0:c1]
            sub: Planes = (world[0][box], world[1][box], world[2][box])
            sel: EllipsisType | np.ndarray = ... if dense else m
            assert prim.uv_u is not None and prim.uv_v is not None and prim.uv_origin is not None
            texel = float(p.get("texel", textures.TEXEL_M.get(prim.material, 0.005)))
            ou, ov = p.get("offset", (0.0, 0.0))
            tu = _plane_coord(sub, prim.uv_u, prim.uv_origin, texel, ou, sel)
            tv = _plane_coord(sub, prim.uv_v, prim.uv_origin, texel, ov, sel)
            col = sample(_tile(prim), tu, tv)
            tint = np.asarray(p.get("tint", (1.0, 1.0, 1.0)), np.float32)
            if prim.material == "wood" and prim.top and "width" in p:
                dv = (tv - np.float32(ov)) * np.float32(texel)
                edge = np.minimum(np.abs(dv), np.abs(np.float32(p["width"]) - dv))
                edge *= np.float32(1 / 0.004)
                np.square(edge, out=edge)
                np.negative(edge, out=edge)
                shade = np.exp(edge)
                shade *= np.float32(-0.45)
                shade += np.float32(1.0)
                col *= shade[..., None]
            col *= tint
        else:
            dense = False
            col = np.empty((count, 3), np.float32)
            col[:] = np.asarray(p.get("tint", (1.0, 1.0, 1.0)), np.float32)
        if dense:
            np.copyto(out[r0:r1, c0:c1], col, where=m[..., None])
        else:
            out[r0:r1, c0:c1][m] = col
        np.copyto(spec[r0:r1, c0:c1], np.float32(p.get("spec", 0.05)), where=m)
    return out, spec


@dataclass
class Light:
    """A point lamp (indoor) or the sun (a far point): position, colour, strength, softness."""

    position: np.ndarray
    color: np.ndarray
    strength: float
    softness_px: float
    directional: bool = False


def shadow_view(light: Light, focus: np.ndarray, span_m: float, res: int) -> View:
    """A camera at the light looking at ``focus`` that sees a span_m-wide area."""
    pos = light.position
    fwd = focus - pos
    dist = float(np.linalg.norm(fwd))
    fwd /= dist
    up = np.array([0.0, 1.0, 0.0]) if abs(fwd[1]) < 0.9 else np.array([1.0, 0, 0])
    x = np.cross(up, fwd)
    x /= np.linalg.norm(x)
    y = np.cross(fwd, x)
    R = np.stack([x, y, fwd])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ pos
    f = res * dist / span_m
    K = np.array([[f, 0, res / 2], [0, f, res / 2], [0, 0, 1]])
    return View(K, T, res, res)


def shadow_factor(light: Light, prims: list[Prim], world: Planes, valid: np.ndarray,
                  focus: np.ndarray, span_m: float, res: int, tops_only: bool = False) -> np.ndarray:
    """1 where a world point (three (H, W) planes) sees the light, 0 in shadow (shadow-map test)."""
    sv = shadow_view(light, focus, span_m, res)
    sr = Raster(sv, normals=False)
    for i, prim in enumerate(prims):
        if not prim.caster:
            continue
        if tops_only and prim.kind == "poly" and prim.normal is not None and prim.normal[2] < 0.5:
            continue  # near-overhead lamps: tops and people carry the silhouette
        sr.draw(i, prim)
    zmap = np.where(np.isfinite(sr.z), sr.z, np.float32(1e6))
    zmap = cv2.erode(zmap, np.ones((2, 2), np.uint8))  # conservative: hide acne at edges
    x, y, z = transform(world, sv.R, sv.t)
    K = sv.K
    inv = np.float32(1.0) / z
    u = x * inv
    u *= np.float32(K[0, 0])
    u += np.float32(K[0, 2])
    v = y * inv
    v *= np.float32(K[1, 1])
    v += np.float32(K[1, 2])
    ref = cv2.remap(zmap, u, v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=1e6)
    bias = np.float32(0.012)
    ref += bias
    lit: np.ndarray = np.less_equal(z, ref).view(np.uint8).astype(np.float32)
    lit[~valid] = 1.0
    if light.softness_px > 0.3:
        lit = cv2.GaussianBlur(lit, (0, 0), light.softness_px)
    return lit
