"""A robot's base pose in the design frame from touch points: the tool at known design points.

The crew jogs the tool onto at least three table markers (or other surveyed points) and
reads the tool position off the robot (its base frame). The rigid transform that maps
those base-frame points onto the markers' design positions is the base pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from appliance.execution.poses import Pose


class CalibrationError(ValueError):
    """The touch points do not determine a base pose (too few, collinear, inconsistent)."""


@dataclass(frozen=True)
class BaseCalibration:
    """The base pose, the RMS residual over the points (m) and the worst point's residual."""

    base: Pose
    rms_m: float
    worst_m: float


def base_from_points(design_m: Sequence[Sequence[float]], base_m: Sequence[Sequence[float]],
                     max_rms_m: float = 0.005) -> BaseCalibration:
    """Design <- base rigid transform from matching points (each [x, y, z] metres)."""
    from scipy.spatial.transform import Rotation

    a, b = np.asarray(design_m, float), np.asarray(base_m, float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise CalibrationError("design and base points must be lists of [x, y, z] of equal length")
    if len(a) < 3:
        raise CalibrationError(f"need at least 3 touch points, got {len(a)}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if np.linalg.matrix_rank(b - cb, tol=1e-3) < 2:
        raise CalibrationError("the touch points are collinear; use points spread over the table")
    rotation, _ = Rotation.align_vectors(a - ca, b - cb)
    m = np.eye(4)
    m[:3, :3] = rotation.as_matrix()
    m[:3, 3] = ca - m[:3, :3] @ cb
    residual = np.linalg.norm((b @ m[:3, :3].T + m[:3, 3]) - a, axis=1)
    rms = float(np.sqrt(np.mean(residual ** 2)))
    if rms > max_rms_m:
        raise CalibrationError(f"touch points disagree by {rms * 1000:.1f} mm RMS "
                               f"(worst {residual.max() * 1000:.1f} mm); check which marker each is")
    return BaseCalibration(Pose.from_matrix(m), rms, float(residual.max()))
