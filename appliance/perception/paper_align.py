"""The paper pipeline's own depth-to-colour alignment, from its strips against the design.

The pose is solved from the colour image (the markers); the depth is registered to colour
only to within a pixel or two, and every strip comes from depth. A misregistration moves
every strip by the same amount (the camera looks straight down, so one camera pixel is
almost the same distance on the design plane everywhere), while a crew's placement error
moves each board (or group of boards) on its own. So the shift is the robust centre of the
strips' offsets from the design members they lie on: each strip lying along a member and
close beside it gives one offset across its axis (a stud tells x, a plate y, a brace
both), and the shift is their least-absolute-deviation solution (half of the strips may be
boards laid off their marks). Offsets along a strip's axis are not used (its ends are cut by
crossing members). An axis with fewer than ``MIN_STRIPS`` strips across it is not moved.
A whole frame laid off its marks the same way cannot be told from a misregistration (as for
any design-based estimate).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from appliance.perception.geometry import INCH, project
from appliance.perception.refinement import intersection, polygon_area, shape_of
from appliance.perception.surface import Surface, shift_image

MIN_STRIPS = 3
REACH_IN = 0.6  # a strip farther than this off a member's axis (across it) is not its own


def _axis_gap(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def strip_offsets(rects: list[np.ndarray], polys: list[np.ndarray],
                  reach_in: float = REACH_IN) -> tuple[np.ndarray, np.ndarray]:
    """For each strip lying along one design member (within 5 degrees, its centre line
    within ``reach_in`` of the member's, overlapping half its length): the member's unit
    normal and the strip's offset along it (inches). Returns (normals (N, 2), offsets (N,))."""
    normals, offsets = [], []
    shapes = [shape_of(p) for p in polys]
    for r in rects:
        s = shape_of(r)
        best = None
        for p, ps in zip(polys, shapes, strict=True):
            if _axis_gap(s.angle, ps.angle) > 5.0:
                continue
            th = np.radians(ps.angle)
            n = np.array([-np.sin(th), np.cos(th)])
            d = float(np.subtract(s.center, ps.center) @ n)
            if abs(d) > reach_in + abs(s.width - ps.width) / 2:
                continue
            if intersection(r, p)[0] < 0.3 * min(polygon_area(r), polygon_area(p)):
                continue
            if best is None or abs(d) < abs(best[1]):
                best = (n, d)
        if best is not None:
            normals.append(best[0])
            offsets.append(best[1])
    return np.reshape(normals, (-1, 2)), np.asarray(offsets, float)


def robust_shift(normals: np.ndarray, offsets: np.ndarray, min_strips: int = MIN_STRIPS,
                 iterations: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """The shift s (inches) minimising sum |n_i . s - d_i| (iteratively reweighted least
    squares), and per design axis whether at least ``min_strips`` strips tell it (an axis
    they do not tell stays 0)."""
    out = np.zeros(2)
    if len(offsets) == 0:
        return out, np.zeros(2, bool)
    seen = (np.abs(normals) > 0.5).sum(axis=0) >= min_strips  # strips across x, across y
    if not seen.any():
        return out, seen
    A = normals[:, seen]
    s = np.zeros(int(seen.sum()))
    w = np.ones(len(offsets))
    for _ in range(iterations):
        sw = np.sqrt(w)
        s_new, *_ = np.linalg.lstsq(A * sw[:, None], offsets * sw, rcond=None)
        if np.allclose(s_new, s, atol=1e-4):
            s = s_new
            break
        s = s_new
        w = 1.0 / np.maximum(np.abs(A @ s - offsets), 0.02)
    out[seen] = s
    return out, seen


def px_per_inch(K: np.ndarray, T: np.ndarray, at_in: tuple[float, float], z_m: float) -> np.ndarray:
    """The camera-pixel displacement (2x2: columns per design x, y inch) at a design point."""
    p = np.array([[at_in[0], at_in[1], z_m / INCH], [at_in[0] + 1, at_in[1], z_m / INCH],
                  [at_in[0], at_in[1] + 1, z_m / INCH]]) * INCH
    uv = project(p, K, T)
    return np.stack([uv[1] - uv[0], uv[2] - uv[0]], axis=1)


@dataclass
class Realign:
    """Measures the surface again with the strips' shift removed (in whole camera pixels,
    as the depth image is registered), when that shift is a pixel or more. On a camera
    axis the strips cannot tell (fewer than ``MIN_STRIPS`` across it: an early build's
    one plate), the surface's own estimate is dropped too: one board's crew offset is not
    the camera's shift."""

    depth_m: np.ndarray
    K: np.ndarray
    T: np.ndarray
    measure: Callable[[np.ndarray], Surface]  # depth image (m) -> surface, no shift estimate
    centre_in: tuple[float, float]

    def __call__(self, shift_in: np.ndarray, told: np.ndarray, surf: Surface) -> Surface | None:
        """The new surface, or None where nothing changes by a whole pixel."""
        J = px_per_inch(self.K, self.T, self.centre_in, surf.levels[-1])
        d = np.rint(J @ shift_in).astype(int)
        # camera axes mostly moved by a design axis the strips do not tell: no shift there
        untold = np.abs(J[:, ~told]).sum(axis=1) > 0.5 * np.abs(J).sum(axis=1)
        d[untold] = -np.asarray(surf.offset)[untold]
        if not d.any():
            return None
        dx, dy = surf.offset[0] + int(d[0]), surf.offset[1] + int(d[1])
        again = self.measure(shift_image(self.depth_m, dx, dy, 0.0))
        again.offset = (dx, dy)
        return again
