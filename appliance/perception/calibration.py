"""Calibration: the workcell's ArUco markers (with depth) give T_camera_design.

Markers lie flat on the table (z = 0) at known design-frame positions (configs/workcell.yaml).
Their detected corners are matched to the layout, a planar PnP gives the pose, and a joint
least-squares refinement over reprojection and depth residuals polishes it. A calibration
whose error is too large (in pixels, or in inches on the table) is refused with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from appliance.camera.frame import Frame
from appliance.errors import FramewrightError
from appliance.perception.geometry import INCH, project, rays_to_plane
from appliance.perception.settings import CalibrationSettings
from appliance.perception.table_plane import (
    TablePlane,
    fit_table_plane,
    solve_pose,
    table_error_in,
)


class CalibrationError(FramewrightError):
    """The markers cannot give a trustworthy T_camera_design (the message says why)."""


@dataclass
class Calibration:
    """A solved camera pose with its quality figures and the layout it was solved against."""

    T_camera_design: np.ndarray
    error_px: float
    error_in: float
    marker_ids: list[int]
    depth_error_m: float | None
    dictionary: str
    residual_in: float = 0.0
    layout: dict[int, np.ndarray] = field(repr=False, default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what `framewright calibrate --json` prints)."""
        return {
            "T_camera_design": [[round(float(v), 6) for v in row] for row in self.T_camera_design],
            "error_px": round(self.error_px, 3),
            "error_in": round(self.error_in, 4),
            "residual_in": round(self.residual_in, 4),
            "markers": self.marker_ids,
            "depth_error_m": None if self.depth_error_m is None else round(self.depth_error_m, 4),
        }


def _get(obj: Any, name: str, default: Any = None) -> Any:
    return obj.get(name, default) if isinstance(obj, dict) else getattr(obj, name, default)


def marker_layout(workcell: Any) -> tuple[str, dict[int, np.ndarray]]:
    """Dictionary name and each marker's 4 corners (design metres, z = 0), TL TR BR BL.

    Corners are listed as seen from above with design y up, the ArUco corner order.
    """
    name = str(_get(workcell, "aruco_dictionary", "DICT_4X4_50"))
    size = float(_get(workcell, "marker_size_m", 0.15))
    layout: dict[int, np.ndarray] = {}
    for m in _get(workcell, "markers", []) or []:
        cx, cy = (float(v) for v in _get(m, "center"))
        h = size / 2
        layout[int(_get(m, "id"))] = np.array(
            [[cx - h, cy + h, 0], [cx + h, cy + h, 0], [cx + h, cy - h, 0], [cx - h, cy - h, 0]])
    return name, layout


def _detector(name: str) -> Any:
    import cv2

    if not hasattr(cv2.aruco, name):
        raise CalibrationError(f"unknown ArUco dictionary {name!r}")
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    return cv2.aruco.ArucoDetector(dictionary, params)


def detect_markers(gray: np.ndarray, dictionary: str) -> dict[int, np.ndarray]:
    """ArUco markers in a grayscale image: id -> corners (4, 2) pixels."""
    corners, ids, _ = _detector(dictionary).detectMarkers(gray)
    if ids is None:
        return {}
    return {int(i): c.reshape(4, 2).astype(float) for i, c in zip(ids.ravel(), corners, strict=True)}


def _gray(color: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2GRAY)


def _pnp(obj: np.ndarray, img: np.ndarray, K: np.ndarray) -> np.ndarray | None:
    import cv2

    ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def _depth_at(depth_m: np.ndarray, uv: np.ndarray, r: int = 3) -> np.ndarray:
    """Median valid depth in a small window around each pixel (NaN where none)."""
    h, w = depth_m.shape
    out = np.full(len(uv), np.nan)
    for k, (u, v) in enumerate(np.round(uv).astype(int)):
        if 0 <= u < w and 0 <= v < h:
            patch = depth_m[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1]
            vals = patch[patch > 0]
            if vals.size:
                out[k] = float(np.median(vals))
    return out


def table_region(workcell: Any, layout: dict[int, np.ndarray]) -> tuple[float, float, float, float]:
    """The table top (x0, y0, x1, y1) metres: the workcell's table, else the markers' extent."""
    table = _get(workcell, "table")
    xr = _get(table, "x_range") if table is not None else None
    if xr is not None:
        yr = _get(table, "y_range")
        return float(xr[0]), float(yr[0]), float(xr[1]), float(yr[1])
    allc = np.concatenate(list(layout.values()))
    return (float(allc[:, 0].min()), float(allc[:, 1].min()), float(allc[:, 0].max()),
            float(allc[:, 1].max()))


_region = table_region  # the name the service's calibration keeper imports


def _initial_pose(found: dict[int, np.ndarray], layout: dict[int, np.ndarray], ids: list[int],
                  K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marker-only PnP, the layout's corner convention tried 4 ways: pose, obj, img."""
    img = np.concatenate([found[i] for i in ids])
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for shift in range(4):
        obj = np.concatenate([np.roll(layout[i], -shift, axis=0) for i in ids])
        T = _pnp(obj, img, K)
        if T is None or T[2, 3] <= 0:
            continue
        err = _rms(project(obj, K, T), img)
        if best is None or err < best[0]:
            best = (err, T, obj)
    if best is None:
        raise CalibrationError("the marker corners admit no camera pose")
    return best[1], best[2], img


def calibrate(frame: Frame, workcell: Any, settings: CalibrationSettings | None = None,
              max_error_in: float | None = None) -> Calibration:
    """Solve T_camera_design from the markers and the table depth; CalibrationError if untrustworthy.

    Marker PnP gives a first pose; the table plane fitted to the depth around it pins the
    tilt and height; a joint least squares over corners and plane gives the pose, and its
    covariance, scaled by ``settings.error_factor``, the reported error bound ``error_in``.
    ``max_error_in`` overrides ``settings.max_error_in`` (the per-frame pose accepts more and
    flags it).
    """
    settings = settings or CalibrationSettings()
    name, layout = marker_layout(workcell)
    if not layout:
        raise CalibrationError("the workcell defines no markers")
    found = {i: c for i, c in detect_markers(_gray(frame.color), name).items() if i in layout}
    if len(found) < settings.min_markers:
        raise CalibrationError(
            f"found {len(found)} of the workcell's {len(layout)} markers "
            f"(ids {sorted(found)}); at least {settings.min_markers} are needed")
    ids = sorted(found)
    K = frame.camera.K()
    region = table_region(workcell, layout)
    T, obj, img = _initial_pose(found, layout, ids, K)
    depth_m = frame.depth_m()
    plane: TablePlane | None = None
    sol = markers_only = solve_pose(T, obj, img, K, None, settings.corner_floor_px)
    if settings.use_depth:
        for band in (settings.plane_band_m, settings.plane_band_m):
            fit = fit_table_plane(depth_m, K, sol.T, region, band, settings.tilt_floor_mrad / 1000,
                                  settings.depth_scale_error)
            if fit is None:
                break
            plane = fit
            sol = solve_pose(sol.T, obj, img, K, plane, settings.corner_floor_px)
    if plane is None and len(ids) < settings.min_markers_without_depth:
        raise CalibrationError(
            f"only {len(ids)} markers (ids {ids}) and too little table depth to fit the table "
            f"plane; {settings.min_markers_without_depth} markers are needed without depth")
    T = sol.T
    error_px = sol.error_px
    on_table = rays_to_plane(img, K, T, 0.0)[:, :2]
    residual_in = _rms(on_table, obj[:, :2]) / INCH
    expected_in = float(np.hypot(table_error_in(sol, K, region), settings.systematic_in))
    error_in = settings.error_factor * expected_in
    centres = np.array([layout[i].mean(axis=0) for i in ids])
    meas = _depth_at(depth_m, project(centres, K, T))
    pred = (centres @ T[:3, :3].T + T[:3, 3])[:, 2]
    depth_error = float(np.nanmedian(np.abs(pred - meas))) if np.isfinite(meas).any() else None
    disagree = sol.plane_sigmas is not None and (
        np.abs(sol.plane_sigmas).max() > settings.max_plane_sigmas
        or (error_px > settings.max_error_px and markers_only.error_px <= settings.max_error_px))
    if disagree:
        raise CalibrationError(
            f"the markers and the table depth disagree (reprojection {error_px:.2f} px with the "
            f"depth plane, {markers_only.error_px:.2f} px without): markers not on the table "
            "plane, or bad depth")
    if error_px > settings.max_error_px:
        raise CalibrationError(
            f"marker reprojection error {error_px:.2f} px exceeds {settings.max_error_px} px "
            "(markers moved relative to the layout, or a wrong workcell file)")
    limit = settings.max_error_in if max_error_in is None else max_error_in
    if error_in > limit:
        raise CalibrationError(
            f"calibration error bound on the table {error_in:.3f} in exceeds "
            f"{limit} in ({len(ids)} markers {ids}"
            + (", no table depth" if plane is None else "") + "): too few or badly spread markers")
    return Calibration(T, error_px, error_in, ids, depth_error, name, residual_in, layout)


def marker_shift(frame: Frame, calibration: Calibration, margin_px: int = 24) -> tuple[int, float]:
    """Markers found near where the calibration expects them, and their median shift (px)."""
    K = frame.camera.K()
    gray = _gray(frame.color)
    h, w = gray.shape
    shifts: list[float] = []
    for mid in calibration.marker_ids:
        expected = project(calibration.layout[mid], K, calibration.T_camera_design)
        x0, y0 = np.floor(expected.min(axis=0)).astype(int) - margin_px
        x1, y1 = np.ceil(expected.max(axis=0)).astype(int) + margin_px
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        if x1 - x0 < 8 or y1 - y0 < 8:
            continue
        seen = detect_markers(np.ascontiguousarray(gray[y0:y1, x0:x1]), calibration.dictionary)
        if mid not in seen:
            continue
        got = seen[mid] + [x0, y0]
        d = np.linalg.norm(got[:, None, :] - expected[None, :, :], axis=2)
        shifts.append(float(np.mean(d.min(axis=1))))  # corner order does not matter here
    return len(shifts), float(np.median(shifts)) if shifts else float("inf")


def markers_moved(frame: Frame, calibration: Calibration, threshold_px: float = 3.0) -> bool:
    """True when the markers are no longer where the calibration put them (recalibrate)."""
    found, shift = marker_shift(frame, calibration, margin_px=int(max(24, 4 * threshold_px)))
    return found == 0 or shift > threshold_px
