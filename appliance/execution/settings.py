"""Behaviour-tree execution: action durations and driver choice."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from appliance.execution.canopen_robots import CanopenRobot

# the one action model lives in planning (simulator, executor timing, `plan optimal`)
from appliance.execution.safety.settings import SafetySettings
from appliance.planning.actions import ActionDurations as ActionDurations


class CanopenSettings(BaseModel):
    """The CAN bus the CiA 402 cobots are on (driver 'canopen'), and the box's own heartbeat."""

    model_config = ConfigDict(extra="forbid")

    interface: str = Field(
        "socketcand", max_length=40,
        description="python-can interface: socketcan, pcan, kvaser, socketcand, virtual",
    )
    channel: str = Field("can0", max_length=80, description="bus channel, e.g. can0, PCAN_USBBUS1")
    host: str = Field("127.0.0.1", max_length=80, description="socketcand server (interface socketcand)")
    port: int = Field(29536, ge=1, le=65535, description="socketcand server port")
    bitrate: int = Field(500_000, ge=10_000, le=1_000_000)
    eds: str = Field(
        "framewright-axis", max_length=200,
        description="device description of an axis that names none: a shipped model name "
        "(drivers/cobots/canopen/eds/) or a path",
    )
    heartbeat_ms: int = Field(
        200, ge=10, le=10_000,
        description="the box's heartbeat period and each node's (1017h); a node silent for two "
        "periods is lost",
    )
    box_timeout_ms: int = Field(
        1000, ge=20, le=60_000,
        description="each node stops (quick stop, fault 8130h) when the box's heartbeat is "
        "missing this long (1016h)",
    )
    sdo_timeout_s: float = Field(0.5, gt=0, le=10, description="one SDO request's answer")
    connect_timeout_s: float = Field(
        5.0, gt=0, le=120, description="a node must answer and enable within this at connect"
    )
    sync_period_ms: int = Field(
        0, ge=0, le=10_000, description="SYNC producer period; 0 = no SYNC (PDOs event-driven)"
    )
    box_node_id: int = Field(
        127, ge=1, le=127, description="the box's own node id (its heartbeat is 0x700 + this)"
    )
    twins: bool = Field(
        False, description="start a CiA 402 drive twin process per robot (its axes; no hardware)"
    )
    robots: dict[str, CanopenRobot] = Field(
        default_factory=dict,
        description="each robot's axes: a gantry or an arm of CiA 402 drives (docs/canopen.md); a robot "
        "not listed is the default gantry at node ids 10n+1..10n+4 (n: its can_node_id)",
    )
    status_period_ms: int = Field(
        100, ge=5, le=1000, description="each drive sends its status PDO at least this often (event timer); "
        "three periods without one and the robot is lost"
    )


class URSettings(BaseModel):
    """Universal Robots e-Series controllers (driver 'ur', through ur-rtde; each robot's `host`)."""

    model_config = ConfigDict(extra="forbid")

    frequency_hz: float = Field(125.0, ge=1, le=500, description="RTDE rate the box asks for (e-Series: up to 500)")
    speed_l: float = Field(0.25, gt=0, le=3.0, description="tool speed of straight (moveL) segments, m/s")
    accel_l: float = Field(1.2, gt=0, le=150, description="tool acceleration of moveL segments, m/s^2")
    speed_j: float = Field(1.05, gt=0, le=3.14, description="joint speed of travel (moveJ) segments, rad/s")
    accel_j: float = Field(1.4, gt=0, le=40, description="joint acceleration of travel segments, rad/s^2")
    stop_decel: float = Field(2.0, gt=0, le=150, description="deceleration of a cancel or halt (stopL), m/s^2")
    keepalive_hz: float = Field(20.0, ge=2, le=250, description="how often the box kicks the controller's RTDE watchdog")
    watchdog_hz: float = Field(
        1.0, ge=0.5, le=100,
        description="the controller stops the program (and the arm) when not kicked this often",
    )
    lost_after_s: float = Field(1.5, gt=0, le=10, description="no new RTDE state this long = robot lost")
    gripper_io: Literal["tool", "standard"] = Field("tool", description="digital output bank of the gripper")
    gripper_output: int = Field(0, ge=0, le=7, description="digital output that closes the gripper (high = closed)")
    gripper_input: int | None = Field(
        None, ge=0, le=7, description="digital input (same bank) that confirms the grip; null = none"
    )
    grip_s: float = Field(0.5, gt=0, le=10, description="time the gripper takes to close or open, s")
    tcp: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], min_length=6, max_length=6,
        description="TCP offset from the flange [x, y, z m, rx, ry, rz rotation vector]",
    )
    connect_timeout_s: float = Field(15.0, gt=0, le=120, description="reach, power on and start the script")
    power_on: bool = Field(True, description="a crew member may power the arm on and release "
                           "its brakes from the box (acknowledge power_on); the box never does it "
                           "by itself; false: only at the pendant")
    twins: bool = Field(
        False, description="start a UR controller emulator per robot in its own process (no hardware); "
        "a robot without a host gets a loopback address of its own; the twin ignores the arm's reach",
    )


class RobotCell(BaseModel):
    """Where one robot stands and how it is reached."""

    model_config = ConfigDict(extra="forbid")

    base: list[float] | None = Field(
        None, min_length=6, max_length=6,
        description="robot base pose in the design frame [x, y, z m, roll, pitch, yaw rad]; "
        "null = from team station_in, z 0, facing the frame (set by `framewright cobot calibrate`)",
    )
    home: list[float] | None = Field(
        None, min_length=6, max_length=6,
        description="safe home pose in the robot's base frame [x, y, z m, roll, pitch, yaw rad]",
    )
    reach_m: float | None = Field(
        None, gt=0, le=5, description="reach radius from the base, m (null = team reach_in)"
    )
    driver: Literal["virtual", "canopen", "ur"] | None = Field(None, description="override")
    host: str | None = Field(None, max_length=80, description="controller address (driver 'ur')")
    calibrated: str | None = Field(None, max_length=200, description="how `base` was measured")


class TargetSettings(BaseModel):
    """How task poses are made from the SCM: approach offsets and grasp spreading."""

    model_config = ConfigDict(extra="forbid")

    approach_m: float = Field(0.10, ge=0, le=1, description="approach/retreat above pick and place")
    grasp_margin: float = Field(
        0.2, ge=0, le=0.5, description="coalition grasp points start this share of the length from each end"
    )


class LivenessSettings(BaseModel):
    """Timeouts that keep a robot from waiting forever."""

    model_config = ConfigDict(extra="forbid")

    motion_timeout_factor: float = Field(
        3.0, ge=1, le=100, description="a motion fails after this many times its nominal duration"
    )
    sync_timeout: float = Field(
        20.0, gt=0, le=3600,
        description="a co-lift partner waits this long at the sync point (cycles in the simulator, "
        "seconds live) before the lift is aborted and put back",
    )
    retry_after: float = Field(
        10.0, gt=0, le=3600, description="an unavailable robot is offered a reset after this long"
    )


class PeopleSettings(BaseModel):
    """How perceived people become regions the planner keeps robots out of."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = Field(True, description="block members with a person over them")
    hold_cycles: int = Field(
        2, ge=0, le=100, description="cycles a region stays blocked after the person is gone"
    )


class ExecutionSettings(BaseModel):
    """Behaviour-tree execution: action durations and driver choice."""

    model_config = ConfigDict(extra="forbid")

    driver: Literal["virtual", "canopen", "ur"] = Field(
        "virtual", description="how cobots are reached (each robot may override it)"
    )
    durations_s: ActionDurations = Field(
        default_factory=lambda: ActionDurations(
            move=6.0, pick=3.0, install=8.0, co_pick=4.0, co_install=10.0, release=1.5,
            put_back=6.0, retreat=3.0,
        ),
        description="action durations of the virtual cobots in the live loop, seconds",
    )
    durations_cycles: ActionDurations = Field(
        default_factory=ActionDurations,
        description="action durations in the task-level simulator, cycles (paper's experiment)",
    )
    failure_rate: float = Field(
        0.0, ge=0, le=1, description="virtual cobots: probability that an action fails"
    )
    canopen: CanopenSettings = Field(default_factory=CanopenSettings)
    ur: URSettings = Field(default_factory=URSettings)
    robots: dict[str, RobotCell] = Field(
        default_factory=dict, description="per robot (by team name): base pose, home, driver"
    )
    targets: TargetSettings = Field(default_factory=TargetSettings)
    liveness: LivenessSettings = Field(default_factory=LivenessSettings)
    people: PeopleSettings = Field(default_factory=PeopleSettings)
    safety: SafetySettings = Field(
        default_factory=SafetySettings, description="supplementary safety functions (not "
        "safety-rated; the cell still needs its own safety-rated devices): docs/safety.md")

    def driver_of(self, robot: str) -> str:
        """The driver kind for one robot (its own override, else the site's)."""
        cell = self.robots.get(robot)
        return cell.driver if cell is not None and cell.driver else self.driver

    def cell(self, robot: str) -> RobotCell:
        """One robot's cell settings (defaults when it has none)."""
        return self.robots.get(robot) or RobotCell()
