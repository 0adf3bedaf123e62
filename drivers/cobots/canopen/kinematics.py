"""Robot poses to axis positions: a gantry's identity plus its origin, an arm's IK through ikpy.

A `Kinematics` turns a tool pose in the robot's base frame (metres, radians) into one value per
axis in the axes' own units (mm for linear axes, degrees for rotary ones), or raises
`Unreachable` with one line saying why. It checks the software limits of every axis itself, so a
target outside them is refused before any set-point is sent.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from appliance.execution.canopen_robots import (
    GANTRY_AXES,
    ArmSettings,
    AxisSettings,
    GantrySettings,
)
from appliance.execution.poses import Pose

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
#: a gantry's tool points down (roll pi, pitch 0) within this
TOOL_DOWN_TOLERANCE = math.radians(1.0)


class Unreachable(ValueError):
    """The pose cannot be reached: outside a software limit, or no IK solution."""


class Kinematics(Protocol):
    """Pose to axis values (units of each axis), and back."""

    axes: list[AxisSettings]

    def solve(self, pose: Pose, seed: list[float] | None = None) -> list[float]: ...

    def forward(self, values: list[float]) -> Pose: ...


def check_limits(axes: list[AxisSettings], names: list[str], values: list[float]) -> None:
    """Raise Unreachable naming the first axis whose value is outside its software limits."""
    for axis, name, value in zip(axes, names, values, strict=True):
        if not axis.min - 1e-9 <= value <= axis.max + 1e-9:
            unit = "mm" if axis.joint == "linear" else "deg"
            raise Unreachable(f"axis {name} (node {axis.node_id}) would go to {value:.1f} {unit}, "
                              f"outside its software limits [{axis.min:g}, {axis.max:g}]")


class GantryKinematics:
    """X, Y, Z follow the tool centre point (from `origin`), C is the tool's yaw; the tool points down."""

    def __init__(self, settings: GantrySettings) -> None:
        self.settings = settings
        self.names = list(GANTRY_AXES)
        self.axes = [settings.axes[a] for a in GANTRY_AXES]

    def solve(self, pose: Pose, seed: list[float] | None = None) -> list[float]:
        """Axis values (mm, mm, mm, degrees) for a tool pose (base frame)."""
        down = Rotation.from_euler("xyz", [math.pi, 0.0, 0.0])
        rot = Rotation.from_euler("xyz", [pose.roll, pose.pitch, pose.yaw])
        tilt = (down.inv() * rot).as_rotvec()
        tilt[2] = 0.0
        if np.linalg.norm(tilt) > TOOL_DOWN_TOLERANCE:
            raise Unreachable("a gantry's tool points straight down; the target is tilted "
                              f"{math.degrees(float(np.linalg.norm(tilt))):.1f} deg")
        yaw = -(down.inv() * rot).as_euler("xyz")[2]  # tool down: the tool's yaw seen from above
        ox, oy, oz = self.settings.origin
        values = [(pose.x - ox) * 1000, (pose.y - oy) * 1000, (pose.z - oz) * 1000, math.degrees(yaw)]
        c = self.axes[3]
        if seed is not None:  # the turn nearest to where C is, within its limits
            while values[3] - seed[3] > 180 and values[3] - 360 >= c.min:
                values[3] -= 360
            while seed[3] - values[3] > 180 and values[3] + 360 <= c.max:
                values[3] += 360
        check_limits(self.axes, self.names, values)
        return values

    def forward(self, values: list[float]) -> Pose:
        """The tool pose at these axis values."""
        ox, oy, oz = self.settings.origin
        rot = Rotation.from_euler("xyz", [math.pi, 0.0, 0.0]) * Rotation.from_euler(
            "xyz", [0.0, 0.0, -math.radians(values[3])])
        roll, pitch, yaw = rot.as_euler("xyz")
        return Pose(ox + values[0] / 1000, oy + values[1] / 1000, oz + values[2] / 1000,
                    float(roll), float(pitch), float(yaw))


class ArmKinematics:
    """An ikpy chain from the URDF or DH model; each solution is checked by forward kinematics."""

    def __init__(self, settings: ArmSettings) -> None:
        try:
            from ikpy.chain import Chain
            from ikpy.link import DHLink, OriginLink, URDFLink
        except ImportError:
            raise Unreachable("an arm's inverse kinematics needs ikpy: pip install 'framewright[arm]'") from None

        self.settings = settings
        self.axes = list(settings.joints)
        self.names = [f"joint {i + 1}" for i in range(len(self.axes))]
        model = settings.model
        logging.getLogger("ikpy").setLevel(logging.ERROR)
        tool = URDFLink("tool", origin_translation=list(model.tool), origin_orientation=[0, 0, 0],
                        joint_type="fixed")
        if model.dh is not None:
            links = [OriginLink()]
            for i, (d, a, alpha, theta) in enumerate(model.dh):
                links.append(DHLink(f"joint_{i + 1}", d=d, a=a, alpha=math.radians(alpha),
                                    theta=math.radians(theta), use_symbolic_matrix=False,
                                    convention=model.convention))
            chain = Chain([*links, tool], active_links_mask=[False, *[True] * len(model.dh), False])
        else:
            path = resolve(model.urdf or "")
            try:
                chain = Chain.from_urdf_file(str(path), base_elements=[model.base_link] if model.base_link else None,
                                             symbolic=False)
            except (OSError, ValueError, KeyError, IndexError, AttributeError) as exc:
                raise Unreachable(f"kinematic model {path} does not load: {exc}") from None
            mask = [link.joint_type != "fixed" for link in chain.links]
            chain = Chain([*chain.links, tool], active_links_mask=[*mask, False])
        self.active = [i for i, on in enumerate(chain.active_links_mask) if on]
        if len(self.active) != len(self.axes):
            raise Unreachable(f"the kinematic model has {len(self.active)} moving joints, "
                              f"the robot {len(self.axes)} axes")
        for i, axis in zip(self.active, self.axes, strict=True):
            chain.links[i].bounds = (math.radians(axis.min), math.radians(axis.max))
        self.chain = chain

    def _full(self, joints_deg: list[float]) -> list[float]:
        full = [0.0] * len(self.chain.links)
        for i, value in zip(self.active, joints_deg, strict=True):
            full[i] = math.radians(value)
        return full

    def solve(self, pose: Pose, seed: list[float] | None = None) -> list[float]:
        """Joint values (degrees) for a tool pose, from the seed (the joints now) when given."""
        target = np.eye(4)
        target[:3, :3] = pose.rotation()
        target[:3, 3] = [pose.x, pose.y, pose.z]
        start = self._full(seed) if seed is not None else self._full([0.5 * (a.min + a.max) for a in self.axes])
        start = [min(max(v, link.bounds[0]), link.bounds[1]) if link.bounds and None not in link.bounds
                 else v for v, link in zip(start, self.chain.links, strict=True)]
        solution = self.chain.inverse_kinematics_frame(target, initial_position=start, orientation_mode="all")
        values = [math.degrees(float(solution[i])) for i in self.active]
        reached = self.chain.forward_kinematics(solution)
        miss = float(np.linalg.norm(reached[:3, 3] - target[:3, 3]))
        turn = float(np.linalg.norm(Rotation.from_matrix(reached[:3, :3].T @ target[:3, :3]).as_rotvec()))
        if miss > self.settings.position_tolerance_m or math.degrees(turn) > self.settings.orientation_tolerance_deg:
            raise Unreachable(f"no IK solution reaches ({pose.x:.3f}, {pose.y:.3f}, {pose.z:.3f}) m: best is "
                              f"{miss * 1000:.1f} mm and {math.degrees(turn):.1f} deg off")
        check_limits(self.axes, self.names, values)
        return values

    def forward(self, values: list[float]) -> Pose:
        """The tool pose at these joint values (degrees)."""
        frame = self.chain.forward_kinematics(self._full(values))
        roll, pitch, yaw = Rotation.from_matrix(frame[:3, :3]).as_euler("xyz")
        return Pose(float(frame[0, 3]), float(frame[1, 3]), float(frame[2, 3]), float(roll), float(pitch),
                    float(yaw))


def resolve(name: str) -> Path:
    """A model file: as given (absolute or from the working directory), else under configs/."""
    path = Path(name)
    if path.is_absolute() or path.exists():
        return path
    return CONFIGS / name


def kinematics_of(settings: GantrySettings | ArmSettings) -> GantryKinematics | ArmKinematics:
    """The kinematics of a described robot (raises Unreachable when the model does not load)."""
    if isinstance(settings, GantrySettings):
        return GantryKinematics(settings)
    return ArmKinematics(settings)
