"""A small z-buffer rasteriser for planar convex polygons and ellipsoids (pinhole camera)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np


@dataclass
class Prim:
    """One drawable: a planar convex polygon or an ellipsoid, in design-frame metres."""

    kind: str  # "poly" | "ellipsoid"
    material: str
    verts: np.ndarray | None = None  # poly: (n, 3) world vertices, convex, any winding
    normal: np.ndarray | None = None  # poly: outward unit normal (world)
    center: np.ndarray | None = None  # ellipsoid: centre (world)
    axes: np.ndarray | None = None  # ellipsoid: 3x3, columns = semi-axes vectors (world)
    uv_origin: np.ndarray | None = None  # texture frame: origin and unit vectors (world)
    uv_u: np.ndarray | None = None
    uv_v: np.ndarray | None = None
    params: dict[str, Any] = field(default_factory=dict)  # per-material knobs (tint, offsets)
    component: str | None = None  # design component this belongs to
    top: bool = False  # is it the component's top face (for visibility shares)
    caster: bool = True  # casts shadows


class View:
    """A pinhole camera looking at the scene: intrinsics, pose and per-pixel rays."""

    def __init__(self, K: np.ndarray, T_cw: np.ndarray, width: int, height: int) -> None:
        self.K = np.asarray(K, dtype=np.float64)
        self.T = np.asarray(T_cw, dtype=np.float64)
        self.R = self.T[:3, :3]
        self.RT = np.ascontiguousarray(self.R.T)
        self.KT = np.ascontiguousarray(self.K.T)
        self.t = self.T[:3, 3]
        self.width, self.height = width, height
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        self.rx = ((np.arange(width) - cx) / fx).astype(np.float32)
        self.ry = ((np.arange(height) - cy) / fy).astype(np.float32)
        self.centre_world = -self.R.T @ self.t

    def to_camera(self, pts: np.ndarray) -> np.ndarray:
        """World points (n, 3) to camera coordinates."""
        return pts @ self.R.T + self.t

    def project(self, pc: np.ndarray) -> np.ndarray:
        """Camera points (n, 3) to pixel coordinates (n, 2)."""
        uv = pc @ self.K.T
        return uv[:, :2] / uv[:, 2:3]

    def world_points(self, z: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Back-project pixels with camera depth z to world points (n, 3)."""
        pc = np.stack([self.rx[cols] * z, self.ry[rows] * z, z], axis=1).astype(np.float64)
        return (pc - self.t) @ self.R


class Raster:
    """Depth, primitive-id and normal buffers filled by z-test.

    ``n`` holds world-frame unit normals as three planes, shape (3, H, W).
    """

    NEAR = 0.05

    def __init__(self, view: View, normals: bool = True) -> None:
        self.view = view
        h, w = view.height, view.width
        self.z = np.full((h, w), np.inf, dtype=np.float32)
        self.ids = np.full((h, w), -1, dtype=np.int32)
        self.n = np.zeros((3, h, w), dtype=np.float32) if normals else None
        self.covers: dict[int, tuple[int, int, int, np.ndarray, np.ndarray]] = {}
        self.bboxes: dict[int, tuple[int, int, int, int]] = {}

    def copy(self) -> Raster:
        """An independent copy of the buffers (frames start from a cached static layer)."""
        out = Raster.__new__(Raster)
        out.view = self.view
        out.z, out.ids = self.z.copy(), self.ids.copy()
        out.n = None if self.n is None else self.n.copy()
        out.covers, out.bboxes = dict(self.covers), dict(self.bboxes)
        return out

    def draw(self, pid: int, prim: Prim) -> None:
        """Rasterise one primitive with id ``pid``."""
        if prim.kind == "poly":
            self._poly(pid, prim)
        else:
            self._ellipsoid(pid, prim)

    def _commit(self, pid: int, r0: int, c0: int, z: np.ndarray, inside: np.ndarray,
                normal: np.ndarray) -> None:
        """Write the pixels of ``pid`` that pass the depth test; ``normal`` (3,) or (3, h, w) world."""
        h, w = z.shape
        zb = self.z[r0:r0 + h, c0:c0 + w]
        win = np.less(z, zb)
        win &= inside
        win &= z > self.NEAR
        if not win.any():
            return
        np.copyto(zb, z, where=win)
        self.bboxes[pid] = (r0, r0 + h, c0, c0 + w)
        np.copyto(self.ids[r0:r0 + h, c0:c0 + w], pid, where=win)
        if self.n is not None:
            nb = self.n[:, r0:r0 + h, c0:c0 + w]
            if normal.ndim == 1:
                for i in range(3):
                    np.copyto(nb[i], np.float32(normal[i]), where=win)
            else:
                np.copyto(nb, normal, where=win[None])

    def _poly(self, pid: int, prim: Prim) -> None:
        v = self.view
        assert prim.verts is not None and prim.normal is not None
        pc = prim.verts @ v.RT + v.t  # camera coordinates
        nc = v.R @ prim.normal
        d = float(nc @ pc[0])
        if d >= 0:  # back face
            return
        if pc[:, 2].min() <= self.NEAR:
            return
        uv = pc @ v.KT
        px = uv[:, :2] / uv[:, 2:3]
        if prim.top:
            self._cover(pid, px, nc, d)
        (u0, v0), (u1, v1) = px.min(axis=0), px.max(axis=0)
        c0, c1 = max(math.floor(u0), 0), min(math.ceil(u1) + 1, v.width)
        r0, r1 = max(math.floor(v0), 0), min(math.ceil(v1) + 1, v.height)
        if c1 <= c0 or r1 <= r0:
            return
        mask = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        px -= (c0, r0)
        px *= 16
        cv2.fillConvexPoly(mask, np.rint(px).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
        n0, n1, n2 = (np.float32(x) for x in nc)
        denom = np.add.outer(n1 * v.ry[r0:r1] + n2, n0 * v.rx[c0:c1])
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.float32(d) / denom
        inside = mask.view(bool)
        if abs(prim.normal[2]) < 0.2:
            # A wall's edge pixels must not poke above its top: clip by world height.
            R, t = v.R, v.t
            z = np.where(np.isfinite(z), z, np.float32(-1.0))
            xs = v.rx[c0:c1][None, :] * z - np.float32(t[0])
            ys = v.ry[r0:r1][:, None] * z - np.float32(t[1])
            zw = np.float32(R[0, 2]) * xs + np.float32(R[1, 2]) * ys + np.float32(R[2, 2]) * (z - np.float32(t[2]))
            lo, hi = prim.verts[:, 2].min() - 1e-3, prim.verts[:, 2].max() + 1e-3
            inside &= (zw >= lo) & (zw <= hi)
        self._commit(pid, r0, c0, z, inside, prim.normal)

    def _cover(self, pid: int, px: np.ndarray, nc: np.ndarray, d: float) -> None:
        """Remember a top face's own pixels and depth (unclipped count) for visibility shares."""
        v = self.view
        c0, r0 = int(np.floor(px[:, 0].min())), int(np.floor(px[:, 1].min()))
        c1, r1 = int(np.ceil(px[:, 0].max())) + 1, int(np.ceil(px[:, 1].max())) + 1
        if (c1 - c0) * (r1 - r0) > 4 * v.width * v.height:
            return
        mask = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        cv2.fillConvexPoly(mask, np.round((px - [c0, r0]) * 16).astype(np.int32), 1, shift=4)
        total = int(mask.sum())
        a0, a1 = max(c0, 0), min(c1, v.width)
        b0, b1 = max(r0, 0), min(r1, v.height)
        if total == 0 or a1 <= a0 or b1 <= b0:
            self.covers[pid] = (total, 0, 0, np.zeros((0, 0), bool), np.zeros((0, 0), np.float32))
            return
        inside = mask[b0 - r0:b1 - r0, a0 - c0:a1 - c0].astype(bool)
        denom = np.float32(nc[0]) * v.rx[a0:a1][None, :] + np.float32(nc[1]) * v.ry[b0:b1][:, None] + np.float32(nc[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.float32(d) / denom
        self.covers[pid] = (total, b0, a0, inside, z)

    def visible_share(self, pid: int, tol: float = 5e-4) -> float:
        """Share of a top face's pixels not hidden by anything nearer (ties are not occlusion)."""
        if pid not in self.covers:
            return 0.0
        total, r0, c0, inside, z = self.covers[pid]
        if total == 0 or inside.size == 0:
            return 0.0
        h, w = inside.shape
        seen = inside & (z <= self.z[r0:r0 + h, c0:c0 + w] + tol)
        return float(seen.sum()) / total

    def _ellipsoid(self, pid: int, prim: Prim) -> None:
        v = self.view
        assert prim.center is not None and prim.axes is not None
        c = v.to_camera(prim.center[None, :])[0]
        a_cam = v.R @ prim.axes  # columns: semi-axes in camera frame
        corners = c + np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)],
                               dtype=float) @ a_cam.T
        if (corners[:, 2] <= self.NEAR).any():
            return
        px = v.project(corners)
        c0 = max(int(np.floor(px[:, 0].min())), 0)
        c1 = min(int(np.ceil(px[:, 0].max())) + 1, v.width)
        r0 = max(int(np.floor(px[:, 1].min())), 0)
        r1 = min(int(np.ceil(px[:, 1].max())) + 1, v.height)
        if c1 <= c0 or r1 <= r0:
            return
        inv = np.linalg.inv(a_cam)
        M = inv.T @ inv  # (X - c)^T M (X - c) = 1
        rx = v.rx[c0:c1][None, :].astype(np.float64)
        ry = v.ry[r0:r1][:, None].astype(np.float64)
        a = (M[0, 0] * rx * rx + M[1, 1] * ry * ry + M[2, 2] + 2 * M[0, 1] * rx * ry
             + 2 * M[0, 2] * rx + 2 * M[1, 2] * ry)
        mc = M @ c
        b = -2 * (mc[0] * rx + mc[1] * ry + mc[2])
        cc = float(c @ mc) - 1.0
        disc = b * b - 4 * a * cc
        inside = disc > 0
        t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
        z = t.astype(np.float32)
        if self.n is None:  # shadow maps need depth only
            self._commit(pid, r0, c0, z, inside, np.zeros(3))
            return
        X = np.stack([rx * t, ry * t + 0 * rx, t], axis=-1) - c
        n = X @ M.T
        n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
        n_world = np.ascontiguousarray((n @ v.R).transpose(2, 0, 1), dtype=np.float32)
        self._commit(pid, r0, c0, z, inside, n_world)
