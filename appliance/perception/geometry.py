"""Pixel <-> design-frame mapping from depth, intrinsics and T_camera_design.

The design frame is in inches in the SCM and metres wherever the camera is involved
(contracts.md). Perception works on a *design raster*: a top-down image of the table
region, axis-aligned with the design, whose cells map to design inches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INCH = 0.0254  # metres per inch


def project(points_m: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Project design-frame points (N, 3) in metres to pixel coordinates (N, 2)."""
    pts = np.asarray(points_m, dtype=float).reshape(-1, 3)
    cam = pts @ T[:3, :3].T + T[:3, 3]
    z = np.where(np.abs(cam[:, 2]) < 1e-9, 1e-9, cam[:, 2])
    u = K[0, 0] * cam[:, 0] / z + K[0, 2]
    v = K[1, 1] * cam[:, 1] / z + K[1, 2]
    return np.stack([u, v], axis=1)


def pixel_rays(width: int, height: int, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised camera rays (x/z, y/z) of every pixel centre, each (H, W) float32."""
    u = (np.arange(width, dtype=np.float32) - np.float32(K[0, 2])) / np.float32(K[0, 0])
    v = (np.arange(height, dtype=np.float32) - np.float32(K[1, 2])) / np.float32(K[1, 1])
    return np.broadcast_to(u[None, :], (height, width)), np.broadcast_to(v[:, None], (height, width))


def backproject(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Design-frame points (H, W, 3) in metres of every pixel; NaN where depth is missing."""
    h, w = depth_m.shape
    rx, ry = pixel_rays(w, h, K)
    d = np.where(depth_m > 0, depth_m, np.nan).astype(np.float32)
    cam = np.stack([rx * d, ry * d, d], axis=-1)
    R, t = T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32)
    return (cam - t) @ R  # R^T (p - t), row-vector form


def height_above_table(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Design z (metres above the table) of every pixel; NaN where depth is missing."""
    h, w = depth_m.shape
    rx, ry = pixel_rays(w, h, K)
    r = T[:3, 2].astype(np.float32)  # third column of R = design z axis in camera coordinates
    t = T[:3, 3].astype(np.float32)
    coef = r[0] * rx + r[1] * ry + r[2]
    z = depth_m.astype(np.float32) * coef - np.float32(r @ t)
    return np.where(depth_m > 0, z, np.nan).astype(np.float32)


def rays_to_plane(pixels: np.ndarray, K: np.ndarray, T: np.ndarray, z_m: float) -> np.ndarray:
    """Intersect the rays of pixels (N, 2) with the design plane z = z_m; design points (N, 3)."""
    px = np.asarray(pixels, dtype=float).reshape(-1, 2)
    rays = np.stack([(px[:, 0] - K[0, 2]) / K[0, 0], (px[:, 1] - K[1, 2]) / K[1, 1],
                     np.ones(len(px))], axis=1)
    R, t = T[:3, :3], T[:3, 3]
    origin = -R.T @ t  # camera centre in the design frame
    dirs = rays @ R  # R^T ray
    s = (z_m - origin[2]) / np.where(np.abs(dirs[:, 2]) < 1e-12, 1e-12, dirs[:, 2])
    return origin[None, :] + s[:, None] * dirs


@dataclass(frozen=True)
class DesignRaster:
    """A top-down raster of the design plane: cell (row, col) <-> design inches."""

    x0: float  # inches, left edge
    y1: float  # inches, top edge (design y up = rows down)
    px_per_inch: float
    width: int
    height: int

    @classmethod
    def around(cls, extent: tuple[float, float, float, float], margin_in: float,
               px_per_inch: float) -> DesignRaster:
        """The raster covering a design extent (inches) plus a margin on every side."""
        x0, y0, x1, y1 = extent
        w = int(np.ceil((x1 - x0 + 2 * margin_in) * px_per_inch))
        h = int(np.ceil((y1 - y0 + 2 * margin_in) * px_per_inch))
        return cls(x0 - margin_in, y1 + margin_in, px_per_inch, w, h)

    def to_px(self, points_in: np.ndarray) -> np.ndarray:
        """Design inches (N, 2) -> raster pixel coordinates (col, row) (N, 2), continuous."""
        p = np.asarray(points_in, dtype=float).reshape(-1, 2)
        return np.stack([(p[:, 0] - self.x0) * self.px_per_inch,
                         (self.y1 - p[:, 1]) * self.px_per_inch], axis=1)

    def to_design(self, px: np.ndarray) -> np.ndarray:
        """Raster pixel coordinates (col, row) (N, 2) -> design inches (N, 2)."""
        p = np.asarray(px, dtype=float).reshape(-1, 2)
        return np.stack([self.x0 + p[:, 0] / self.px_per_inch,
                         self.y1 - p[:, 1] / self.px_per_inch], axis=1)

    def cell_centres_in(self) -> tuple[np.ndarray, np.ndarray]:
        """Design x and y (inches) of every cell centre, each (H, W)."""
        xs = self.x0 + (np.arange(self.width) + 0.5) / self.px_per_inch
        ys = self.y1 - (np.arange(self.height) + 0.5) / self.px_per_inch
        return np.broadcast_to(xs[None, :], (self.height, self.width)), np.broadcast_to(
            ys[:, None], (self.height, self.width))


def fill_cells(mask: np.ndarray, px: np.ndarray, origin: tuple[float, float] = (0, 0),
               value: int = 1) -> np.ndarray:
    """Fill the polygon ``px`` (raster cells: cell c spans [c, c+1)) into ``mask``, whose
    element (0, 0) is cell ``origin`` (column, row); returns ``mask``.

    fillPoly takes integer coordinates as pixel centres, so the polygon moves by half a cell;
    vertices at 1/16 cell.
    """
    import cv2

    pts = np.round((np.asarray(px, float) - [origin[0] + 0.5, origin[1] + 0.5]) * 16)
    cv2.fillPoly(mask, [pts.astype(np.int32)], value, shift=4)
    return mask


def centres_inside(shape: tuple[int, int], px: np.ndarray,
                   origin: tuple[float, float] = (0, 0)) -> np.ndarray:
    """(rows, cols) bool: the cells whose centre lies inside the polygon ``px`` (raster
    cells, cell c spans [c, c+1)); element (0, 0) is cell ``origin`` (column, row).

    Unlike :func:`fill_cells` (fillPoly also takes the cells its outline passes through,
    a cell more on the right and bottom), a polygon n cells wide gives n cells: an edge
    lies where the boards' edges lie.
    """
    poly = np.asarray(px, float) - [origin[0], origin[1]]
    y = np.arange(shape[0], dtype=float)[:, None] + 0.5
    x = np.arange(shape[1], dtype=float)[None, :] + 0.5
    inside = np.zeros(shape, bool)
    for (x1, y1), (x2, y2) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if y1 == y2:
            continue
        spans = (y1 <= y) != (y2 <= y)  # even-odd crossing of a ray towards +x
        xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= spans & (x < xc)
    return inside


class PoseCache:
    """A small cache of what a camera pose (K, T) determines (sampling maps, edge models):
    a cell's camera is fixed, but a pose solved again for every frame differs from the last
    in its last digits, so poses match within a tolerance (1e-5: micrometres on the table),
    not by their bytes."""

    def __init__(self, size: int = 32) -> None:
        self.size = size
        self.items: list[tuple[object, np.ndarray, np.ndarray, object]] = []

    def get(self, key: object, K: np.ndarray, T: np.ndarray) -> object | None:
        """The value stored for ``key`` under a pose within tolerance of (K, T), else None."""
        K, T = np.asarray(K, float), np.asarray(T, float)
        for k, k2, t2, value in self.items:
            if k == key and np.allclose(t2, T, rtol=0, atol=1e-5) and np.allclose(
                    k2, K, rtol=0, atol=1e-6):
                return value
        return None

    def put(self, key: object, K: np.ndarray, T: np.ndarray, value: object) -> None:
        """Store ``value`` (the oldest entry goes when full)."""
        if len(self.items) >= self.size:
            self.items.pop(0)
        self.items.append((key, np.array(K, float), np.array(T, float), value))


_MAP_CACHE = PoseCache(16)


def raster_maps(raster: DesignRaster, K: np.ndarray, T: np.ndarray,
                z_m: float) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps sampling the camera image at each raster cell lifted to plane z = z_m."""
    key = (raster, round(z_m, 6))
    hit = _MAP_CACHE.get(key, K, T)
    if hit is not None:
        return hit  # type: ignore[return-value]
    xs, ys = raster.cell_centres_in()
    pts = np.stack([xs.ravel() * INCH, ys.ravel() * INCH, np.full(xs.size, z_m)], axis=1)
    uv = project(pts, K, T).astype(np.float32)
    maps = (uv[:, 0].reshape(raster.height, raster.width).copy(),
            uv[:, 1].reshape(raster.height, raster.width).copy())
    _MAP_CACHE.put(key, K, T, maps)
    return maps


def to_raster(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray], nearest: bool = False,
              fill: float = 0) -> np.ndarray:
    """Resample a camera-image array into the design raster with precomputed maps."""
    import cv2

    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.remap(image, maps[0], maps[1], interp, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=fill)
