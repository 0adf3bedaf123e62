"""The table plane from depth, and a marker + plane pose with an honest error bound.

The markers alone pin the pose poorly when few are visible (three nearly in a row leave the
tilt about their line almost free). The table top is a large plane the depth camera sees
everywhere, so its fit pins the tilt and, within the depth scale error, the camera height.
:func:`solve_pose` combines both in one weighted least squares and propagates the corner
noise and the plane uncertainty to the expected error on the table (inches).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from appliance.perception.geometry import INCH, project, rays_to_plane

BLOCK = 8  # depth is averaged over BLOCK x BLOCK pixel blocks
INLIER_MAX_M = 0.025  # widest inlier band about the plane (the flattest lumber is 3.8 cm up)


@dataclass
class TablePlane:
    """z = a x + b y + c (+ offsets about a centroid) in the frame of the pose it was fit in."""

    T_fit: np.ndarray  # the pose whose design frame the coefficients refer to
    a: float
    b: float
    c: float  # height of the table at (xm, ym), metres
    xm: float
    ym: float
    sigma_ab: np.ndarray  # std of a, b (radians, small-angle)
    sigma_c: float  # std of the plane height at the centroid, metres
    points: int
    rms_m: float

    def normal_camera(self) -> np.ndarray:
        """Unit normal of the table (pointing up from it) in camera coordinates."""
        n = np.array([-self.a, -self.b, 1.0])
        return self.T_fit[:3, :3] @ (n / np.linalg.norm(n))

    def point_camera(self) -> np.ndarray:
        """The plane point above the centroid, camera coordinates."""
        return self.T_fit[:3, :3] @ np.array([self.xm, self.ym, self.c]) + self.T_fit[:3, 3]


def _blocks(depth_m: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera points (N, 3) of fully valid BLOCK x BLOCK depth blocks and each block's std."""
    h, w = depth_m.shape
    hb, wb = h // BLOCK, w // BLOCK
    blk = depth_m[:hb * BLOCK, :wb * BLOCK].astype(np.float32).reshape(hb, BLOCK, wb, BLOCK)
    valid = (blk > 0).all(axis=(1, 3))
    mean = blk.mean(axis=(1, 3))
    std = blk.std(axis=(1, 3))
    vs, us = np.nonzero(valid)
    d = mean[vs, us].astype(float)
    u = us * BLOCK + (BLOCK - 1) / 2
    v = vs * BLOCK + (BLOCK - 1) / 2
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], axis=1)
    return cam, std[vs, us].astype(float)


def fit_table_plane(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray,
                    region: tuple[float, float, float, float], band_m: float,
                    tilt_floor: float, depth_scale_error: float) -> TablePlane | None:
    """Robust plane fit to the depth of the table top, starting within ``band_m`` of T's z = 0.

    Depth is averaged over small blocks (edges, where a block's depth spreads, are dropped),
    so the table (0) separates from the flattest lumber (1.5 in). ``region`` (x0, y0, x1, y1)
    metres bounds the table top. The inlier band is re-centred on each new fit, so a wrong
    starting tilt does not truncate the fit. The covariance is the least-squares one,
    inflated for correlated depth noise, with floors for table flatness / depth distortion
    (``tilt_floor`` rad) and the depth scale error.
    """
    cam, spread = _blocks(depth_m, K)
    if len(cam) < 100:
        return None
    pts = (cam - T[:3, 3]) @ T[:3, :3]
    x0, y0, x1, y1 = region
    inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
    inside &= spread < 3.0 * max(float(np.median(spread[inside])) if inside.any() else 0.0, 1e-3)
    pts, d = pts[inside], cam[inside, 2]
    if len(pts) < 100:
        return None
    xm, ym = float(pts[:, 0].mean()), float(pts[:, 1].mean())
    A = np.c_[pts[:, 0] - xm, pts[:, 1] - ym, np.ones(len(pts))]
    r = pts[:, 2]
    sel = np.abs(r) < band_m
    coef = np.zeros(3)
    for _ in range(6):
        if sel.sum() < 100:
            return None
        coef = np.linalg.lstsq(A[sel], pts[sel, 2], rcond=None)[0]
        r = pts[:, 2] - A @ coef
        mad = float(np.median(np.abs(r[sel]))) * 1.4826
        sel = np.abs(r) < min(max(3.0 * mad, 0.004), INLIER_MAX_M)
    r = r[sel]
    sigma = float(np.sqrt(np.mean(r ** 2)))
    cov = np.linalg.inv(A[sel].T @ A[sel]) * sigma ** 2 * 2.0  # neighbouring blocks correlate
    s_ab = np.sqrt(np.diag(cov)[:2] + tilt_floor ** 2)
    s_c = float(np.sqrt(cov[2, 2] + (depth_scale_error * float(np.median(d[sel]))) ** 2))
    return TablePlane(T.copy(), float(coef[0]), float(coef[1]), float(coef[2]), xm, ym, s_ab,
                      s_c, int(sel.sum()), sigma)


def _pose(x: np.ndarray, T0: np.ndarray) -> np.ndarray:
    """T0 moved by the local increment x = (rotation vector, translation) in camera frame.

    A local parameterisation: a global rotation vector is singular at 180 degrees, which is
    exactly where a camera looking straight down sits.
    """
    import cv2

    dR = cv2.Rodrigues(np.asarray(x[:3], float))[0]
    P = np.eye(4)
    P[:3, :3] = dR @ T0[:3, :3]
    P[:3, 3] = dR @ T0[:3, 3] + x[3:]
    return P


def plane_residuals(P: np.ndarray, plane: TablePlane) -> np.ndarray:
    """Tilt (2) and height (1) disagreement of pose P with the plane, in plane sigmas."""
    n, q = plane.normal_camera(), plane.point_camera()
    R0 = plane.T_fit[:3, :3]
    z = P[:3, 2]
    tilt = np.array([z @ R0[:, 0] - n @ R0[:, 0], z @ R0[:, 1] - n @ R0[:, 1]]) / plane.sigma_ab
    height = (z @ (q - P[:3, 3])) / plane.sigma_c  # design z of the plane point under P
    return np.concatenate([tilt, [height]])


@dataclass
class PoseSolution:
    """A solved pose with its residual figures and parameter covariance."""

    T: np.ndarray
    cov: np.ndarray  # of the local increment about T (see _pose)
    sigma_px: float
    error_px: float
    plane_sigmas: np.ndarray | None


def solve_pose(T0: np.ndarray, obj: np.ndarray, img: np.ndarray, K: np.ndarray,
               plane: TablePlane | None, corner_floor_px: float) -> PoseSolution:
    """Weighted least squares over corner reprojection and the table-plane prior."""
    from scipy.optimize import least_squares

    sigma = max(corner_floor_px, 0.5)
    base = np.asarray(T0, float)
    for _ in range(2):  # solve, re-estimate the corner noise from the residuals, solve again
        s = sigma

        def residuals(v: np.ndarray, s: float = s, base: np.ndarray = base) -> np.ndarray:
            P = _pose(v, base)
            r = (project(obj, K, P) - img).ravel() / s
            return r if plane is None else np.concatenate([r, plane_residuals(P, plane)])

        sol = least_squares(residuals, np.zeros(6), method="lm", max_nfev=200)
        base = _pose(sol.x, base)
        reproj = (project(obj, K, base) - img).ravel()
        dof = max(reproj.size - (3 if plane is not None else 6), 1)
        sigma = max(float(np.sqrt(np.sum(reproj ** 2) / dof)), corner_floor_px)
    s = sigma

    def final(v: np.ndarray) -> np.ndarray:
        P = _pose(v, base)
        r = (project(obj, K, P) - img).ravel() / s
        return r if plane is None else np.concatenate([r, plane_residuals(P, plane)])

    J = _jacobian(final, np.zeros(6))
    cov = np.linalg.pinv(J.T @ J)
    P = base
    err_px = float(np.sqrt(np.mean(np.sum((project(obj, K, P) - img).reshape(-1, 2) ** 2, axis=1))))
    ps = None if plane is None else plane_residuals(P, plane)
    return PoseSolution(P, cov, sigma, err_px, ps)


def table_error_in(sol: PoseSolution, K: np.ndarray, region: tuple[float, float, float, float],
                   eps: float = 1e-6) -> float:
    """Expected RMS error (inches) of table points mapped through the pose (linearised)."""
    x0, y0, x1, y1 = region
    gx, gy = np.meshgrid(np.linspace(x0, x1, 7), np.linspace(y0, y1, 4))
    probe = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    px = project(probe, K, sol.T)
    Jp = _jacobian(lambda v: rays_to_plane(px, K, _pose(v, sol.T), 0.0)[:, :2].ravel(),
                   np.zeros(6), eps)
    var = np.einsum("ij,jk,ik->i", Jp, sol.cov, Jp)
    return float(np.sqrt(max(var.sum(), 0.0) / len(probe))) / INCH


def _jacobian(fn: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
              eps: float = 1e-6) -> np.ndarray:
    """Forward-difference Jacobian of fn at x."""
    base = fn(x)
    J = np.empty((base.size, x.size))
    for k in range(x.size):
        dx = x.copy()
        dx[k] += eps
        J[:, k] = (fn(dx) - base) / eps
    return J
