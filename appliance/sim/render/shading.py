"""Deferred shading: per-pixel albedo from texture tiles, lamps or sun with shadow maps."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from appliance.sim.render import textures
from appliance.sim.render.raster import Prim, Raster, View  # noqa: F401


def sample(tile: np.ndarray, tu: np.ndarray, tv: np.ndarray) -> np.ndarray:
    """Bilinear, wrapping texture lookup at texel coordinates; returns (n, 3)."""
    n = tu.shape[0]
    w = 1024
    rows = (n + w - 1) // w
    pad = rows * w - n
    mu = np.pad(tu.astype(np.float32), (0, pad)).reshape(rows, w)
    mv = np.pad(tv.astype(np.float32), (0, pad)).reshape(rows, w)
    out = cv2.remap(tile, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1, 3)[:n]


def _tile(prim: Prim) -> np.ndarray:
    p = prim.params
    m = prim.material
    if m == "marker":
        return textures.marker(int(p["dict"]), int(p["id"]))
    fn = getattr(textures, m)
    return fn(int(p.get("variant", 0)) % textures.VARIANTS)


def transform(pts: np.ndarray, R: np.ndarray, t: np.ndarray | None = None) -> np.ndarray:
    """Apply x -> R x + t to an (..., 3) float32 array channel by channel (fast for images)."""
    R = np.asarray(R, np.float32)
    out = np.empty_like(pts, dtype=np.float32)
    x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
    for i in range(3):
        out[..., i] = R[i, 0] * x + R[i, 1] * y + R[i, 2] * z
        if t is not None:
            out[..., i] += np.float32(t[i])
    return out


def albedo(raster: Raster, prims: list[Prim], world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel albedo (H, W, 3) and specular strength (H, W) for the visible primitives."""
    h, w = raster.ids.shape
    out = np.zeros((h, w, 3), np.float32)
    spec = np.zeros((h, w), np.float32)
    for pid, (r0, r1, c0, c1) in raster.bboxes.items():
        prim = prims[pid]
        sub = raster.ids[r0:r1, c0:c1]
        m = sub == pid
        if not m.any():
            continue
        p = prim.params
        dense = m.mean() > 0.5
        if prim.kind == "poly":
            if dense:
                P = world[r0:r1, c0:c1].reshape(-1, 3) - prim.uv_origin.astype(np.float32)
            else:
                P = world[r0:r1, c0:c1][m] - prim.uv_origin.astype(np.float32)
            du = P @ prim.uv_u.astype(np.float32)
            dv = P @ prim.uv_v.astype(np.float32)
            texel = float(p.get("texel", textures.TEXEL_M.get(prim.material, 0.005)))
            ou, ov = p.get("offset", (0.0, 0.0))
            col = sample(_tile(prim), du / texel + ou, dv / texel + ov)
            if prim.material == "wood" and prim.top and "width" in p:
                edge = np.minimum(np.abs(dv), np.abs(p["width"] - dv))
                col *= (1.0 - 0.45 * np.exp(-((edge / 0.004) ** 2)))[:, None]
        else:
            dense = False
            col = np.ones((int(m.sum()), 3), np.float32)
        col = col * np.asarray(p.get("tint", (1.0, 1.0, 1.0)), np.float32)
        if dense:
            np.copyto(out[r0:r1, c0:c1], col.reshape(r1 - r0, c1 - c0, 3), where=m[..., None])
        else:
            out[r0:r1, c0:c1][m] = col
        spec[r0:r1, c0:c1][m] = float(p.get("spec", 0.05))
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


def shadow_factor(light: Light, prims: list[Prim], world: np.ndarray, valid: np.ndarray,
                  focus: np.ndarray, span_m: float, res: int, tops_only: bool = False) -> np.ndarray:
    """1 where a world point (H, W, 3) sees the light, 0 in shadow (shadow-map test)."""
    sv = shadow_view(light, focus, span_m, res)
    sr = Raster(sv, normals=False)
    for i, prim in enumerate(prims):
        if not prim.caster:
            continue
        if tops_only and prim.kind == "poly" and prim.normal is not None and prim.normal[2] < 0.5:
            continue  # near-overhead lamps: tops and people carry the silhouette
        sr.draw(i, prim)
    zmap = np.where(np.isfinite(sr.z), sr.z, 1e6).astype(np.float32)
    zmap = cv2.erode(zmap, np.ones((2, 2), np.uint8))  # conservative: hide acne at edges
    pc = transform(world, sv.R, sv.t)
    K = sv.K
    u = (K[0, 0] * pc[..., 0] / pc[..., 2] + K[0, 2]).astype(np.float32)
    v = (K[1, 1] * pc[..., 1] / pc[..., 2] + K[1, 2]).astype(np.float32)
    ref = cv2.remap(zmap, u, v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=1e6)
    bias = 0.012
    lit = (pc[..., 2] <= ref + bias).astype(np.float32)
    lit[~valid] = 1.0
    if light.softness_px > 0.3:
        lit = cv2.GaussianBlur(lit, (0, 0), light.softness_px)
    return lit
