"""6-D poses: metres and radians, in the design frame or a robot's base frame."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

INCH_M = 0.0254
#: R = Rz(yaw) Ry(pitch) Rx(roll): intrinsic z-y'-x" angles, in scipy's notation
EULER = "ZYX"


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (m) and fixed-axis roll/pitch/yaw (rad), R = Rz(yaw) Ry(pitch) Rx(roll).

    `frame` names what the pose is expressed in: "design" (the table, z up, x along the
    wall) or a robot's name (that robot's base frame).
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    frame: str = "design"

    @classmethod
    def from_list(cls, values: list[float] | tuple[float, ...], frame: str = "design") -> Pose:
        """A pose from [x, y, z, roll, pitch, yaw] (missing trailing values are 0)."""
        v = [float(a) for a in values] + [0.0] * (6 - len(values))
        return cls(v[0], v[1], v[2], v[3], v[4], v[5], frame)

    @classmethod
    def from_matrix(cls, m: np.ndarray, frame: str = "design") -> Pose:
        """A pose from a 4x4 homogeneous transform (at gimbal lock all the turn goes to yaw)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock notice
            yaw, pitch, roll = Rotation.from_matrix(m[:3, :3]).as_euler(EULER)
        return cls(float(m[0, 3]), float(m[1, 3]), float(m[2, 3]), float(roll), float(pitch),
                   float(yaw), frame)

    def as_list(self) -> list[float]:
        """[x, y, z, roll, pitch, yaw]."""
        return [self.x, self.y, self.z, self.roll, self.pitch, self.yaw]

    def rotation(self) -> np.ndarray:
        """The 3x3 rotation matrix."""
        return self._rotation().as_matrix()

    def _rotation(self) -> Rotation:
        return Rotation.from_euler(EULER, [self.yaw, self.pitch, self.roll])

    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform (frame <- pose)."""
        m = np.eye(4)
        m[:3, :3] = self.rotation()
        m[:3, 3] = (self.x, self.y, self.z)
        return m

    def rotvec(self) -> tuple[float, float, float]:
        """The orientation as an axis-angle vector (what UR controllers take)."""
        v = self._rotation().as_rotvec()
        return (float(v[0]), float(v[1]), float(v[2]))

    def compose(self, other: Pose) -> Pose:
        """This transform followed by `other` (other is expressed in this pose's frame)."""
        return Pose.from_matrix(self.matrix() @ other.matrix(), self.frame)

    def relative_to(self, base: Pose, name: str) -> Pose:
        """This design-frame pose expressed in the frame `base` (a robot base named `name`)."""
        return Pose.from_matrix(np.linalg.inv(base.matrix()) @ self.matrix(), name)

    def raised(self, dz: float) -> Pose:
        """The same orientation, dz metres higher along its frame's z (approach / retreat)."""
        return Pose(self.x, self.y, self.z + dz, self.roll, self.pitch, self.yaw, self.frame)

    def distance(self, other: Pose) -> float:
        """Straight-line distance between the two positions, metres."""
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))

    def __str__(self) -> str:
        """Short text for logs: position in mm and yaw in degrees."""
        return (f"{self.frame}({self.x * 1000:.0f}, {self.y * 1000:.0f}, {self.z * 1000:.0f} mm, "
                f"yaw {math.degrees(self.yaw):.1f} deg)")


TOOL_DOWN = math.pi  # roll that points a tool's z axis at the table
