"""A tiny ray-cast RGB-D scene for perception tests (independent of the simulator's style)."""

from __future__ import annotations

import cv2
import numpy as np

from appliance.camera.frame import CameraInfo, Frame
from appliance.design.model import Design
from appliance.perception.geometry import INCH, rays_to_plane

LAYOUT = {
    "aruco_dictionary": "DICT_4X4_50",
    "marker_size_m": 0.15,
    "markers": [{"id": 0, "center": [-0.20, -0.20]}, {"id": 1, "center": [3.05, -0.22]},
                {"id": 2, "center": [6.30, -0.20]}, {"id": 3, "center": [6.30, 2.67]},
                {"id": 4, "center": [3.05, 2.69]}, {"id": 5, "center": [-0.20, 2.67]}],
}


def camera_pose(height_m: float = 3.8, target=(3.048, 1.2336), tilt_deg: float = 0.0,
                yaw_deg: float = 0.0) -> np.ndarray:
    """T_camera_design of a camera looking straight down (optionally tilted / yawed)."""
    base = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]], dtype=float)
    yaw, tilt = np.radians(yaw_deg), np.radians(tilt_deg)
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    R = Rx @ base @ Rz.T
    centre = np.array([target[0], target[1], height_m])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ centre
    return T


def _marker_texture(layout: dict, ppm: float, x0: float, y1: float, tex: np.ndarray) -> None:
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, layout["aruco_dictionary"]))
    size = layout["marker_size_m"]
    side = int(round(size * ppm))
    for m in layout["markers"]:
        img = cv2.aruco.generateImageMarker(dictionary, m["id"], side, borderBits=1)
        c0 = int(round((m["center"][0] - size / 2 - x0) * ppm))
        r0 = int(round((y1 - (m["center"][1] + size / 2)) * ppm))
        pad = side // 4
        tex[r0 - pad:r0 + side + pad, c0 - pad:c0 + side + pad] = 255
        tex[r0:r0 + side, c0:c0 + side] = img[:, :, None]


def render(design: Design, installed: set[str], T: np.ndarray | None = None, seed: int = 0,
           lumber=(200, 170, 120), table=(90, 90, 95), depth_noise_m: float = 0.01,
           occluder: tuple[float, float, float, float] | None = None,
           hole_share: float = 0.0, layout: dict = LAYOUT) -> Frame:
    """Colour + aligned depth of the design's installed members on a table with markers."""
    rng = np.random.default_rng(seed)
    cam = CameraInfo()
    T = camera_pose() if T is None else T
    K = cam.K()
    h, w = cam.height, cam.width
    uv = np.stack(np.meshgrid(np.arange(w) + 0.0, np.arange(h) + 0.0), axis=-1).reshape(-1, 2)
    # Table: z = 0, textured with the markers.
    ppm = 400.0
    x0, x1, y0, y1 = -0.6, 6.7, -0.6, 3.1
    tex = np.empty((int((y1 - y0) * ppm), int((x1 - x0) * ppm), 3), np.uint8)
    tex[:] = table
    _marker_texture(layout, ppm, x0, y1, tex)
    p0 = rays_to_plane(uv, K, T, 0.0)
    col = ((p0[:, 0] - x0) * ppm).astype(np.float32)
    row = ((y1 - p0[:, 1]) * ppm).astype(np.float32)
    color = cv2.remap(tex, col.reshape(h, w), row.reshape(h, w), cv2.INTER_AREA,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=(40, 40, 40)).reshape(-1, 3)
    hit_z = np.zeros(len(uv))
    hit_pts = p0
    tops = sorted({c.geometry.z_range[1] for c in design.components if c.component_id in installed})
    for top in tops:  # ascending: higher surfaces overwrite lower ones
        pz = rays_to_plane(uv, K, T, top * INCH)
        inside = np.zeros(len(uv), bool)
        for c in design.components:
            if c.component_id not in installed or c.geometry.z_range[1] != top:
                continue
            poly = (np.array(c.geometry.corners) * INCH).astype(np.float32)
            x, y = pz[:, 0], pz[:, 1]
            bb = (x >= poly[:, 0].min()) & (x <= poly[:, 0].max()) & (y >= poly[:, 1].min()) & (
                y <= poly[:, 1].max())
            idx = np.flatnonzero(bb)
            if idx.size:
                pts = np.stack([x[idx], y[idx]], axis=1).astype(np.float32)
                res = _inside_many(poly, pts)
                inside[idx[res >= 0]] = True
        hit_z[inside] = top * INCH
        hit_pts = np.where(inside[:, None], pz, hit_pts)
        tint = np.array(lumber, float) * rng.uniform(0.9, 1.1)
        color[inside] = np.clip(tint + rng.normal(0, 8, (inside.sum(), 3)), 0, 255)
    cam_pts = hit_pts @ T[:3, :3].T + T[:3, 3]
    depth = cam_pts[:, 2] + rng.normal(0, depth_noise_m, len(uv))
    depth = depth.reshape(h, w)
    color = color.reshape(h, w, 3).astype(np.uint8)
    if occluder is not None:  # a box (design inches x0 y0 x1 y1) 1 m above the table
        ox0, oy0, ox1, oy1 = occluder
        p1 = rays_to_plane(uv, K, T, 1.0)
        m = ((p1[:, 0] >= ox0 * INCH) & (p1[:, 0] <= ox1 * INCH) & (p1[:, 1] >= oy0 * INCH)
             & (p1[:, 1] <= oy1 * INCH)).reshape(h, w)
        color[m] = (60, 30, 120)
        depth[m] = ((p1 @ T[:3, :3].T + T[:3, 3])[:, 2].reshape(h, w))[m]
    noise = rng.normal(0, 3, color.shape)
    color = np.clip(color + noise, 0, 255).astype(np.uint8)
    d16 = np.clip(depth / cam.depth_scale, 0, 65535).astype(np.uint16)
    if hole_share > 0:
        d16[rng.random(d16.shape) < hole_share] = 0
    cam.T_camera_design = T.tolist()
    return Frame(color=color, depth=d16, camera=cam, truth={"installed": sorted(installed)})


def _inside_many(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Point-in-convex-polygon for many points (the footprints are convex): 1 in, -1 out."""
    n = len(poly)
    area = sum(poly[i, 0] * poly[(i + 1) % n, 1] - poly[(i + 1) % n, 0] * poly[i, 1]
               for i in range(n))
    orient = 1.0 if area >= 0 else -1.0
    ok = np.ones(len(pts), bool)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        cross = (b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0])
        ok &= cross * orient >= -1e-9
    return np.where(ok, 1.0, -1.0)
