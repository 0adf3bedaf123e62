"""How a CANopen robot is built from CiA 402 axes: a gantry (X, Y, Z, C) or an articulated arm.

`execution.canopen.robots.<name>` describes one robot (docs/canopen.md has a worked example of
each; configs/canopen-gantry.yaml and configs/canopen-arm.yaml are complete site files). The
driver (drivers/cobots/canopen/) turns these into profile-position set-points; this module only
checks the shape of the description, so bad input is one line before anything connects.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

#: the four axes of a gantry and what each one moves (C: rotation of the tool about Z)
GANTRY_AXES = ("x", "y", "z", "c")


class HomingSettings(BaseModel):
    """Homing (6060h = 6) of one axis; runs only when the crew acknowledges 'home'."""

    model_config = ConfigDict(extra="forbid")

    method: int = Field(35, ge=-128, le=127, description="6098h homing method (35/37: current position)")
    speed_switch: float = Field(50.0, gt=0, description="6099h:01 search for the switch, units/s")
    speed_zero: float = Field(5.0, gt=0, description="6099h:02 search for zero, units/s")
    acceleration: float = Field(200.0, gt=0, description="609Ah homing acceleration, units/s^2")
    offset: float = Field(0.0, description="607Ch home offset, units (mm or degrees)")
    required: bool = Field(True, description="the axis takes no motion until it has been homed")
    timeout_s: float = Field(60.0, gt=0, le=600, description="homing must finish within this")


class AxisSettings(BaseModel):
    """One CiA 402 drive: its node, device description, units, limits and motion profile."""

    model_config = ConfigDict(extra="forbid")

    node_id: int = Field(..., ge=1, le=127, description="the drive's CANopen node id")
    eds: str | None = Field(
        None, max_length=300,
        description="device description (EDS or DCF): a shipped name (drivers/cobots/canopen/eds/) or a "
        "path; null = execution.canopen.eds",
    )
    joint: Literal["linear", "rotary"] = Field("linear", description="linear: mm; rotary: degrees")
    increments_per_unit: float | Literal["factor_group"] = Field(
        1000.0, description="position increments per mm (linear) or per degree (rotary); "
        "'factor_group': read 608Fh/6091h/6092h from the drive (feed constant in feed_unit)",
    )
    feed_unit: float = Field(
        0.001, gt=0, description="with factor_group: the unit of the feed constant 6092h in mm or degrees "
        "(0.001 = micrometres)",
    )
    direction: Literal[1, -1] = Field(1, description="-1 when the drive counts against the robot's axis")
    offset: float = Field(0.0, description="robot axis value (mm / degrees) at drive position 0")
    min: float = Field(..., description="software limit, mm or degrees (written to 607Dh:01)")
    max: float = Field(..., description="software limit, mm or degrees (written to 607Dh:02)")
    velocity: float = Field(..., gt=0, description="6081h profile velocity at full speed, units/s")
    acceleration: float = Field(..., gt=0, description="6083h profile acceleration, units/s^2")
    deceleration: float | None = Field(None, gt=0, description="6084h; null = the acceleration")
    quick_stop_deceleration: float | None = Field(
        None, gt=0, description="6085h deceleration of a quick stop (hold, stops); null = 4 x deceleration"
    )
    following_error: float = Field(5.0, gt=0, description="6065h following error window, units")
    following_error_ms: int = Field(50, ge=1, le=65535, description="6066h following error time out")
    homing: HomingSettings | None = Field(None, description="null: the drive needs no homing")

    @model_validator(mode="after")
    def _limits(self) -> AxisSettings:
        if self.min >= self.max:
            raise ValueError(f"min {self.min:g} must be below max {self.max:g}")
        return self


class GripperSettings(BaseModel):
    """A gripper valve on a digital output (60FEh of a drive, or 6200h of a CiA 401 module)."""

    model_config = ConfigDict(extra="forbid")

    node_id: int = Field(..., ge=1, le=127, description="the node whose output drives the gripper")
    eds: str | None = Field(None, max_length=300, description="that node's device description "
                            "(null: the axis on that node's, or the shipped I/O module for a node without an axis)")
    index: int = Field(0x60FE, ge=0x2000, le=0x9FFF, description="output object: 60FEh (CiA 402) or 6200h (CiA 401)")
    subindex: int = Field(1, ge=0, le=255, description="sub-index of the output word")
    bit: int = Field(16, ge=0, le=31, description="output bit that closes the gripper (60FEh: 16-31 are free)")
    closed_input: tuple[int, int, int] | None = Field(
        None, description="[index, sub-index, bit] of an input that confirms the grip (e.g. 60FDh, 0, 16)"
    )
    grip_s: float = Field(0.3, gt=0, le=10, description="time the gripper takes to close or open")


class KinematicModel(BaseModel):
    """The arm's kinematic model: a URDF file, or classic/modified DH rows, one per joint."""

    model_config = ConfigDict(extra="forbid")

    urdf: str | None = Field(None, max_length=300, description="URDF file (relative: to the working directory, then configs/)")
    base_link: str | None = Field(None, max_length=80, description="URDF link the chain starts at")
    dh: list[tuple[float, float, float, float]] | None = Field(
        None, description="per joint [d m, a m, alpha deg, theta offset deg]"
    )
    convention: Literal["classic", "modified"] = Field("classic", description="DH convention")
    tool: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="tool centre point from the flange, m")

    @model_validator(mode="after")
    def _one_source(self) -> KinematicModel:
        if (self.urdf is None) == (self.dh is None):
            raise ValueError("give the model as either urdf or dh")
        return self


class GantrySettings(BaseModel):
    """A portal robot over the table: X, Y, Z linear axes and C rotating the tool about Z."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["gantry"] = "gantry"
    axes: dict[str, AxisSettings] = Field(..., description="x, y, z (linear, mm) and c (rotary, degrees)")
    gripper: GripperSettings | None = Field(None, description="null: no gripper")
    origin: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="the tool centre point at axes zero, in the robot's base frame, m"
    )

    @model_validator(mode="after")
    def _axes(self) -> GantrySettings:
        missing = [a for a in GANTRY_AXES if a not in self.axes]
        extra = [a for a in self.axes if a not in GANTRY_AXES]
        if missing or extra:
            raise ValueError(f"a gantry has axes x, y, z, c; missing {missing or 'none'}, unknown {extra or 'none'}")
        if self.axes["c"].joint != "rotary" or any(self.axes[a].joint != "linear" for a in "xyz"):
            raise ValueError("x, y, z are linear axes and c is rotary")
        _unique_nodes(list(self.axes.values()))
        return self


class ArmSettings(BaseModel):
    """An articulated arm whose joints are CiA 402 drives; the box solves its inverse kinematics."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["arm"] = "arm"
    joints: list[AxisSettings] = Field(..., min_length=1, max_length=12, description="base to flange, rotary")
    model: KinematicModel
    gripper: GripperSettings | None = None
    position_tolerance_m: float = Field(0.001, gt=0, le=0.05, description="IK solution must reach within this")
    orientation_tolerance_deg: float = Field(0.5, gt=0, le=10, description="and be turned within this")

    @model_validator(mode="after")
    def _joints(self) -> ArmSettings:
        if any(j.joint != "rotary" for j in self.joints):
            raise ValueError("arm joints are rotary (degrees)")
        if self.model.dh is not None and len(self.model.dh) != len(self.joints):
            raise ValueError(f"the DH model has {len(self.model.dh)} rows for {len(self.joints)} joints")
        _unique_nodes(self.joints)
        return self


CanopenRobot = Annotated[GantrySettings | ArmSettings, Field(discriminator="kind")]


def _unique_nodes(axes: list[AxisSettings]) -> None:
    ids = [a.node_id for a in axes]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"node ids {dup} are used by more than one axis")


def default_gantry(base_node: int) -> GantrySettings:
    """The gantry the twins simulate when a robot has no description: nodes base+1..base+4, gripper on Z."""

    def axis(n: int, lo: float, hi: float, joint: Literal["linear", "rotary"] = "linear") -> AxisSettings:
        return AxisSettings(node_id=base_node + n, joint=joint, min=lo, max=hi,
                            velocity=1000.0 if joint == "linear" else 360.0,
                            acceleration=4000.0 if joint == "linear" else 1440.0,
                            increments_per_unit=1000.0 if joint == "linear" else 100.0,
                            following_error=20.0)

    return GantrySettings(
        axes={"x": axis(1, -8000.0, 8000.0), "y": axis(2, -8000.0, 8000.0), "z": axis(3, -1500.0, 1500.0),
              "c": axis(4, -360.0, 360.0, "rotary")},
        gripper=GripperSettings(node_id=base_node + 3, grip_s=0.2))

