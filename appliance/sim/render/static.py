"""Per-scene static layer: floor, table and markers rasterised and textured once, then reused.

In the live loop the scene (camera, table, floor, markers) stays fixed and only members,
clutter and people change, so the environment's depth, ids, normals, albedo and specular
strength are cached per (camera, environment primitives) and each frame starts from a copy.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np

from appliance.sim.render import shading
from appliance.sim.render.raster import Prim, Raster, View

CACHE_SIZE = 2  # scenes kept (about 35 MB each at 1280 x 720)


@dataclass
class StaticLayer:
    """The environment drawn alone: raster buffers plus albedo and specular strength."""

    raster: Raster
    albedo: np.ndarray  # (H, W, 3) float32
    spec: np.ndarray  # (H, W) float32
    count: int  # primitives in the layer (ids 0 .. count - 1)


_CACHE: OrderedDict[str, StaticLayer] = OrderedDict()
_RAYS: OrderedDict[str, shading.Planes] = OrderedDict()


def _view_key(view: View) -> bytes:
    return view.K.tobytes() + view.T.tobytes() + np.array([view.width, view.height]).tobytes()


def _prim_key(prim: Prim) -> bytes:
    parts: list[bytes] = [prim.kind.encode(), prim.material.encode(), bytes([prim.top, prim.caster])]
    for arr in (prim.verts, prim.normal, prim.center, prim.axes, prim.uv_origin, prim.uv_u, prim.uv_v):
        parts.append(b"-" if arr is None else np.asarray(arr, np.float64).tobytes())
    for k in sorted(prim.params):
        parts.append(k.encode() + np.asarray(prim.params[k], np.float64).tobytes())
    return b"|".join(parts)


def rays(view: View) -> shading.Planes:
    """World-frame ray direction of every pixel with unit camera z (three (H, W) planes)."""
    key = hashlib.sha1(_view_key(view)).hexdigest()
    if key not in _RAYS:
        R = view.R.astype(np.float32)
        rx, ry = view.rx[None, :], view.ry[:, None]
        _RAYS[key] = tuple(np.ascontiguousarray(R[0, i] * rx + R[1, i] * ry + R[2, i])  # type: ignore[assignment]
                           for i in range(3))
        while len(_RAYS) > CACHE_SIZE:
            _RAYS.popitem(last=False)
    return _RAYS[key]


def world_points(view: View, z: np.ndarray) -> shading.Planes:
    """World point of every pixel as three float32 planes (nothing seen = 50 m along the ray)."""
    zf = np.where(np.isfinite(z), z, np.float32(50.0))
    centre = view.centre_world
    out = []
    for i, d in enumerate(rays(view)):
        p = d * zf
        p += np.float32(centre[i])
        out.append(p)
    return out[0], out[1], out[2]


def static_layer(view: View, env: list[Prim]) -> StaticLayer:
    """The cached environment layer for this camera and these primitives (built on a miss)."""
    h = hashlib.sha1(_view_key(view))
    for prim in env:
        h.update(_prim_key(prim))
    key = h.hexdigest()
    layer = _CACHE.get(key)
    if layer is not None:
        _CACHE.move_to_end(key)
        return layer
    raster = Raster(view)
    for i, prim in enumerate(env):
        raster.draw(i, prim)
    alb, spec = shading.albedo(raster, env, world_points(view, raster.z))
    layer = StaticLayer(raster, alb, spec, len(env))
    _CACHE[key] = layer
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return layer


def half_vectors(view: View, direction: np.ndarray) -> shading.Planes:
    """Unit half vectors between each pixel's view direction (towards the camera) and ``direction``."""
    d = np.asarray(direction, np.float64)
    d = d / np.linalg.norm(d)
    rx, ry, rz = rays(view)
    norm = rx * rx
    norm += ry * ry
    norm += rz * rz
    inv = np.float32(-1.0) / cv2.sqrt(norm)  # towards the camera: -ray / |ray|
    comps = []
    for r, di in zip((rx, ry, rz), d, strict=True):
        c = r * inv
        c += np.float32(di)
        comps.append(c)
    norm = comps[0] * comps[0]
    norm += comps[1] * comps[1]
    norm += comps[2] * comps[2]
    inv = np.float32(1.0) / (cv2.sqrt(norm) + np.float32(1e-6))
    return comps[0] * inv, comps[1] * inv, comps[2] * inv
