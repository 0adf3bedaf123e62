"""Does a camera pose fit the frame's depth? The check for a pose no marker confirms.

Two independent tests, both from depth alone:
- the table plane: the largest flat surface nearest the camera must lie at the pose's z = 0
  (tilt and camera height); a wrong nominal pose fails here first;
- member tops: where the depth shows surfaces at the members' top height must line up with
  the design's footprints under the pose, on the left and on the right half of the frame
  separately (a shift, a turn or a wrong scale shows as a misregistration of either half).

The verdict is ``ok`` only when both tests positively confirm the pose (to about an inch:
depth alone can do no better); ``wrong`` when either positively contradicts it;
``unverified`` when the frame cannot tell (an empty table, members only in one direction,
no depth).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from appliance.design.model import Design
from appliance.perception.geometry import INCH, DesignRaster, raster_maps, to_raster
from appliance.perception.geometry import project as _project
from appliance.perception.surface import smoothed_height
from appliance.perception.table_plane import _blocks

Verdict = Literal["ok", "wrong", "unverified"]

TILT_OK_MRAD = 1.5  # a pose within this of the table's tilt is fine (0.2 in at 3.8 m)
TILT_WRONG_MRAD = 3.0
# ... plus this many standard errors of the table plane's fitted tilt (a small table seen by
# a D435 at 3.8 m is fitted to 1-2 mrad; the whole reference table to a few tenths)
TILT_SIGMAS_OK = 2.0
TILT_SIGMAS_WRONG = 4.0
HEIGHT_WRONG_REL = 0.015  # camera height vs the table: the depth scale is good to ~1 %
# Member tops registered within this: the pose fits. Depth alone cannot do much better: the
# colour/depth registration of a RealSense is good to a pixel or two (~0.5 in at 3.8 m) and
# boards lie up to half an inch off their footprints before they are nailed.
SHIFT_OK_IN = 1.0
SHIFT_WRONG_IN = 2.0
SEARCH_IN = 8.0  # the registration looks this far
PX_PER_IN = 2.0
TABLE_EDGE_M = 0.05  # the table plane is looked for this far inside the table's edges
MEMBER_GROW_IN = 2.0  # ... and this far off the design's footprints (boards lie a little off)
MIN_TABLE_BLOCKS = 200  # fewer bare-table depth blocks (8 x 8 px) under the pose: cannot tell

Table = tuple[float, float, float, float]


@dataclass
class PoseCheck:
    """The verdict, its reason and the figures behind it."""

    verdict: Verdict
    reason: str
    tilt_mrad: float | None = None
    height_error_m: float | None = None
    shifts_in: list[tuple[float, float] | None] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (state.json's `pose.check`)."""
        return {"verdict": self.verdict, "reason": self.reason,
                "tilt_mrad": None if self.tilt_mrad is None else round(self.tilt_mrad, 2),
                "height_error_m": None if self.height_error_m is None else round(
                    self.height_error_m, 4),
                "shifts_in": [None if s is None else [round(float(s[0]), 2), round(float(s[1]), 2)]
                              for s in self.shifts_in]}


def dominant_plane(depth_m: np.ndarray, K: np.ndarray, iterations: int = 120,
                   band_m: float = 0.015, keep: np.ndarray | None = None,
                   cam_spread: tuple[np.ndarray, np.ndarray] | None = None,
                   ) -> tuple[np.ndarray, float, float, float] | None:
    """The table as seen in depth: unit normal (towards the camera), camera height above it
    and the share of flat depth on it, and the standard error of its tilt (mrad); the nearest
    of the large planes (the floor is farther).

    ``keep`` (bool per depth block of :func:`_blocks`, or ``cam_spread`` given with it) limits
    the search to the blocks that may show the table; without it the whole image is searched.
    """
    cam, spread = cam_spread if cam_spread is not None else _blocks(depth_m, K)
    if keep is not None:
        cam, spread = cam[keep], spread[keep]
    if len(cam) < 200:
        return None
    flat = spread < 3.0 * max(float(np.median(spread)), 1e-3)
    pts = cam[flat]
    rng = np.random.default_rng(0)
    sample = pts[rng.choice(len(pts), min(len(pts), 3000), replace=False)]
    best: tuple[float, np.ndarray, float] | None = None
    for _ in range(iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = float(np.linalg.norm(n))
        if norm < 1e-9:
            continue
        n /= norm
        if n[2] > 0:
            n = -n  # towards the camera (camera z looks away from it)
        h = -float(n @ a)
        if h <= 0:
            continue
        share = float(np.mean(np.abs(sample @ n + h) < band_m))
        if share < 0.25:
            continue
        if best is None or h < best[2] - 0.05 or (abs(h - best[2]) <= 0.05 and share > best[0]):
            best = (share, n, h)
    if best is None:
        return None
    _, n, h = best
    sv = np.ones(3)
    count = 0
    for _ in range(3):  # least squares over every flat block near the plane
        # within three robust sigmas of the blocks' scatter about it: a band narrower than the
        # depth noise (a D435 at 3.8 m) would keep the first guess's tilt
        r = np.abs(pts @ n + h)
        near = r[r < 0.1]
        band = max(band_m, 3.0 * 1.4826 * float(np.median(near))) if len(near) else band_m
        inl = pts[r < band]
        centroid = inl.mean(axis=0)
        _, sv, vt = np.linalg.svd(inl - centroid, full_matrices=False)
        n = vt[2] if vt[2][2] < 0 else -vt[2]
        h = -float(n @ centroid)
        count = len(inl)
    share = float(np.mean(np.abs(pts @ n + h) < band))
    # the fitted normal's standard error: residual RMS over the blocks' in-plane spread (a
    # small table, or noisy depth, pins the tilt less)
    se_mrad = 1000 * float(sv[2]) / (max(float(np.sqrt(max(count - 3, 1))), 1.0)
                                     * max(float(sv[1]), 1e-9))
    return n, h, share, se_mrad


def table_blocks(cam: np.ndarray, T: np.ndarray, table: Table,
                 design: Design | None = None, edge_m: float = TABLE_EDGE_M,
                 member_grow_in: float = MEMBER_GROW_IN) -> np.ndarray:
    """Which depth blocks (camera points) lie where the pose puts the bare table top: inside
    the table rectangle (``edge_m`` in from its edges) and off the design's footprints
    (members stand on the table: their tops are a plane too)."""
    import cv2

    pts = (cam - T[:3, 3]) @ T[:3, :3]  # design metres under the pose
    x0, y0, x1, y1 = table
    keep = ((pts[:, 0] >= x0 + edge_m) & (pts[:, 0] <= x1 - edge_m)
            & (pts[:, 1] >= y0 + edge_m) & (pts[:, 1] <= y1 - edge_m))
    if design is None or not keep.any():
        return keep
    raster = DesignRaster.around(design.extent(), member_grow_in + 1.0, 1.0)
    mask: np.ndarray = np.zeros((raster.height, raster.width), np.uint8)
    for c in design.components:
        px = raster.to_px(np.asarray(c.geometry.corners, float))
        cv2.fillConvexPoly(mask, np.round(px * 16).astype(np.int32), 1, shift=4)
    g = int(round(member_grow_in))
    mask = cv2.dilate(mask, np.ones((2 * g + 1, 2 * g + 1), np.uint8))
    cells = raster.to_px(pts[:, :2] / INCH)
    col, row = np.floor(cells[:, 0]).astype(int), np.floor(cells[:, 1]).astype(int)
    on = (col >= 0) & (col < raster.width) & (row >= 0) & (row < raster.height)
    member = np.zeros(len(pts), bool)
    member[on] = mask[row[on], col[on]].astype(bool)
    return keep & ~member


def plane_check(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray,
                table: Table | None = None, design: Design | None = None,
                ) -> tuple[Verdict, str, float | None, float | None]:
    """Tilt (mrad) and camera-height error of the pose against the table plane in depth.

    The table is looked for where the pose puts it (``table``, x0 y0 x1 y1 design metres:
    the workcell's table or the markers' extent), off the members: a floor around a small
    table, or walls filling much of the view, is not taken for it. Without ``table`` the
    nearest large plane of the whole image is used.
    """
    if table is None:
        found = dominant_plane(depth_m, K)
    else:
        cam, spread = _blocks(depth_m, K)
        keep = table_blocks(cam, T, table, design)
        if int(keep.sum()) < MIN_TABLE_BLOCKS:
            return ("unverified", f"too little bare table where the pose puts it "
                    f"({int(keep.sum())} depth blocks)", None, None)
        found = dominant_plane(depth_m, K, keep=keep, cam_spread=(cam, spread))
    if found is None:
        return "unverified", "no table plane in the depth", None, None
    n, h, _, se = found
    up = T[:3, 2]  # the design z axis in camera coordinates
    tilt = float(np.arccos(np.clip(float(n @ up), -1, 1))) * 1000
    height = float((-T[:3, :3].T @ T[:3, 3])[2])
    err = height - h
    if tilt > TILT_WRONG_MRAD + TILT_SIGMAS_WRONG * se:
        return "wrong", (f"the table in depth is tilted {np.degrees(tilt / 1000):.2f} deg from the pose's "
                         "table plane"), tilt, err
    if abs(err) > HEIGHT_WRONG_REL * h:
        return "wrong", (f"the pose puts the camera {height:.3f} m above the table, the depth "
                         f"{h:.3f} m"), tilt, err
    if tilt > TILT_OK_MRAD + TILT_SIGMAS_OK * se:
        return "unverified", (f"the table tilt disagrees by {tilt:.1f} mrad (fit to "
                              f"{se:.1f} mrad)"), tilt, err
    return "ok", "", tilt, err


def _peak(corr: np.ndarray, r: int, axis: int) -> tuple[float, float, float]:
    """Sub-cell peak offset (cells) of a centred correlation along ``axis`` (0 rows, 1 cols),
    its value, and how much it drops 3 in away along that axis (share of the peak)."""
    cy, cx = corr.shape[0] // 2, corr.shape[1] // 2
    win = corr[cy - r:cy + r + 1, cx - r:cx + r + 1]
    iy, ix = np.unravel_index(int(np.argmax(win)), win.shape)
    top = float(win[iy, ix])
    if top <= 0:
        return 0.0, 0.0, 0.0
    line = win[:, ix] if axis == 0 else win[iy, :]
    i = iy if axis == 0 else ix
    off = float(i)
    if 0 < i < len(line) - 1:
        d = line[i - 1] - 2 * line[i] + line[i + 1]
        if d < 0:
            off += 0.5 * (line[i - 1] - line[i + 1]) / d
    k = int(round(3 * PX_PER_IN))
    near = [line[j] for j in (i - k, i + k) if 0 <= j < len(line)]
    drop = 1 - max(near) / top if near else 0.0
    return off - r, top, float(drop)


def _footprints(design: Design, raster: DesignRaster, top_in: float) -> dict[str, np.ndarray]:
    """Footprint masks of the members at the top level: vertical ones pin design x, horizontal
    ones design y (diagonals are left out)."""
    import cv2

    out = {"x": np.zeros((raster.height, raster.width), np.float32),
           "y": np.zeros((raster.height, raster.width), np.float32)}
    for c in design.components:
        if abs(c.geometry.z_range[1] - top_in) > 1e-3:
            continue
        s = abs(np.sin(np.radians(c.geometry.orientation_deg)))
        key = "x" if s > 0.95 else "y" if s < 0.3 else None
        if key is not None:
            px = raster.to_px(np.asarray(c.geometry.corners, float)) - 0.5  # cell centres
            cv2.fillConvexPoly(out[key], np.round(px * 16).astype(np.int32), 1.0, shift=4)
    return out


def member_check(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray,
                 design: Design) -> tuple[Verdict, str, list[tuple[float, float] | None]]:
    """Register member tops seen in depth to the design's footprints: design x from vertical
    members and y from horizontal ones, in each half of the frame (so a turn or a wrong
    scale shows too); shifts per half (x, y) in inches, None where not measurable."""
    tops = sorted({round(c.geometry.z_range[1], 4) for c in design.components})
    top_in = tops[-1]
    raster = DesignRaster.around(design.extent(), SEARCH_IN + 2, PX_PER_IN)
    maps = raster_maps(raster, K, T, top_in * INCH)
    height = to_raster(smoothed_height(depth_m, K, T), maps, nearest=True, fill=np.nan)
    seen = (np.abs(height - top_in * INCH) < 1.2 * INCH).astype(np.float32)
    seen_f = np.conj(np.fft.rfft2(seen))
    fps = _footprints(design, raster, top_in)
    r = int(SEARCH_IN * PX_PER_IN)
    x0, _, x1, _ = design.extent()
    mid = int(raster.to_px(np.array([[(x0 + x1) / 2, 0.0]]))[0, 0])
    shifts: list[tuple[float, float] | None] = []
    wrong: list[str] = []
    unsure: list[str] = []
    for name, cols in (("left", slice(0, mid)), ("right", slice(mid, raster.width))):
        got: dict[str, float | None] = {}
        for key, mask in fps.items():
            half = np.zeros_like(mask)
            half[:, cols] = mask[:, cols]
            # corr[d] = sum seen(p + d) * half(p): where the design must move to meet the depth
            corr = np.fft.fftshift(np.fft.irfft2(np.conj(np.fft.rfft2(half)) * np.conj(seen_f),
                                                 s=seen.shape))
            off, value, drop = _peak(corr, r, 1 if key == "x" else 0)
            if value < 40 * PX_PER_IN ** 2 or drop < 0.4:
                got[key] = None
                continue
            got[key] = float(off / PX_PER_IN if key == "x" else -off / PX_PER_IN)
        dx, dy = got["x"], got["y"]
        if dx is None or dy is None:
            unsure.append(f"{name} half: too few {'vertical' if dx is None else 'horizontal'} "
                          "members seen to register")
        shifts.append(None if dx is None and dy is None else (dx or 0.0, dy or 0.0))
        for axis, v in (("x", dx), ("y", dy)):
            if v is None:
                continue
            if abs(v) > SHIFT_WRONG_IN:
                wrong.append(f"members in the {name} half lie {v:+.1f} in off their footprints "
                             f"in design {axis} under the pose")
            elif abs(v) > SHIFT_OK_IN:
                unsure.append(f"{name} half registers {v:+.1f} in off in {axis}")
    if wrong:
        return "wrong", "; ".join(wrong), shifts
    if unsure:
        return "unverified", "; ".join(unsure), shifts
    return "ok", "", shifts


def check_pose(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray,
               design: Design | None, table: Table | None = None) -> PoseCheck:
    """Both tests; ``ok`` only when both confirm the pose. ``table``: where the table top
    lies (design metres, x0 y0 x1 y1), see :func:`plane_check`."""
    verdict, reason, tilt, err = plane_check(depth_m, K, T, table, design)
    if verdict == "wrong":
        return PoseCheck("wrong", reason, tilt, err)
    if design is None:
        return PoseCheck("unverified", reason or "no design to register member tops to", tilt, err)
    m_verdict, m_reason, shifts = member_check(depth_m, K, T, design)
    if m_verdict == "wrong":
        return PoseCheck("wrong", m_reason, tilt, err, shifts)
    if verdict == "ok" and m_verdict == "ok":
        return PoseCheck("ok", "the table plane and the member tops fit the pose", tilt, err, shifts)
    return PoseCheck("unverified", "; ".join(r for r in (reason, m_reason) if r), tilt, err, shifts)


def table_drift(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray,
                region: tuple[float, float, float, float],
                frame_extent_m: tuple[float, float, float, float] | None = None,
                samples: int = 24) -> tuple[float, float] | None:
    """Cheap per-frame check that the table still lies at the pose's z = 0: the robust
    height offset (m) and tilt (mrad) of the bare table strips around the frame, from a
    sparse grid of depth pixels; None when too little bare table shows."""
    x0, y0, x1, y1 = region
    gx, gy = np.meshgrid(np.linspace(x0 + 0.05, x1 - 0.05, samples),
                         np.linspace(y0 + 0.05, y1 - 0.05, samples // 2))
    pts = np.c_[gx.ravel(), gy.ravel()]
    if frame_extent_m is not None:
        fx0, fy0, fx1, fy1 = frame_extent_m
        inside = (pts[:, 0] > fx0 - 0.05) & (pts[:, 0] < fx1 + 0.05) & (
            pts[:, 1] > fy0 - 0.05) & (pts[:, 1] < fy1 + 0.05)
        pts = pts[~inside]
    uv = np.round(_project(np.c_[pts, np.zeros(len(pts))], K, T)).astype(int)
    h, w = depth_m.shape
    ok = (uv[:, 0] >= 2) & (uv[:, 0] < w - 2) & (uv[:, 1] >= 2) & (uv[:, 1] < h - 2)
    pts, uv = pts[ok], uv[ok]
    if len(pts) < 12:
        return None
    d = np.array([np.median(depth_m[v - 2:v + 3, u - 2:u + 3]) for u, v in uv])
    rays = np.c_[(uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(uv))]
    cam = rays * d[:, None]
    z = (cam - T[:3, 3]) @ T[:3, :3][:, 2]  # design z of each seen point
    good = (d > 0) & (np.abs(z) < 0.1)
    if good.sum() < 12:
        return None
    A = np.c_[pts[good] - pts[good].mean(axis=0), np.ones(int(good.sum()))]
    coef = np.linalg.lstsq(A, z[good], rcond=None)[0]
    for _ in range(2):  # drop clutter standing on the table
        r = z[good] - A @ coef
        keep = np.abs(r) < max(3 * 1.4826 * float(np.median(np.abs(r))), 0.01)
        if keep.sum() < 12:
            return None
        coef = np.linalg.lstsq(A[keep], z[good][keep], rcond=None)[0]
    return float(coef[2]), float(np.hypot(coef[0], coef[1]) * 1000)
