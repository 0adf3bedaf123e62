"""`execution.safety` in the site configuration: every parameter of the supplementary safety
functions, its default and where the default comes from (docs/safety.md lists them again)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class SeparationSettings(BaseModel):
    """Speed and separation monitoring, ISO/TS 15066:2016 clause 5.5.4 (formula 1):

    S_p = S_h + S_r + S_s + C + Z_d + Z_r, with S_h = v_h (T_r + T_s), S_r = v_r T_r,
    S_s = v_r^2 / (2 a_stop) (or the robot's measured stopping distance, ISO 10218-1 annex B).
    """

    model_config = ConfigDict(extra="forbid")

    enabled: bool = Field(True, description="slow and stop robots for people the camera sees")
    person_speed_mps: float = Field(
        1.6, gt=0, le=5, description="v_h: a person's approach speed (ISO 13855:2010, 1.6 m/s walking)")
    reaction_s: float = Field(
        0.6, gt=0, le=10, description="T_r: the box's reaction time: one camera frame at the "
        "loop's rate (0.5 s at 2 Hz) + detection and command latency (measure: make bench)")
    stopping_s: float = Field(
        0.3, gt=0, le=10, description="T_s: the robot's stopping time at full speed (UR e-Series "
        "stop category 2 data sheets: 0.2-0.5 s; measure yours, ISO 10218-1 annex B)")
    stop_decel_mps2: float = Field(
        2.0, gt=0, le=150, description="a_stop: deceleration of a controlled stop, for S_s")
    robot_speed_mps: float = Field(
        0.5, gt=0, le=5, description="v_r at full speed: the fastest tool speed the box commands "
        "(UR speed_l, the CANopen profile velocity)")
    reduced_speed: float = Field(
        0.25, gt=0, le=1, description="speed fraction inside the protective separation distance "
        "(0.25 x 0.5 m/s = 0.125 m/s, below the 0.25 m/s of ISO 10218-1 reduced speed)")
    intrusion_m: float = Field(
        0.38, ge=0, le=2, description="C: intrusion distance, ISO 13855 C = 8 (d - 14) mm with "
        "d = 62 mm, the smallest blob the camera reports (6 in^2)")
    person_uncertainty_m: float = Field(
        0.10, ge=0, le=2, description="Z_d: the person's position uncertainty (depth noise at "
        "~2 m, raster, the box's calibration error)")
    robot_uncertainty_m: float = Field(
        0.05, ge=0, le=2, description="Z_r: the robot's position uncertainty (reported TCP, "
        "the arm's links as capsules of `arm_radius_m`)")
    arm_radius_m: float = Field(
        0.08, gt=0, le=1, description="radius of the capsules around each arm link that explain "
        "the robot's own arm in the depth image (UR5e/UR10e forearm ~0.075 m)")
    resume_clear_s: float = Field(
        2.0, ge=0, le=120, description="a robot stopped or slowed for a person resumes after the "
        "person has been clear (beyond the distance) this long")
    detection_reduced_s: float = Field(
        1.0, gt=0, le=60, description="no person detection this long (no depth, camera down): "
        "reduced speed")
    detection_stop_s: float = Field(
        3.0, gt=0, le=120, description="no person detection this long: stop (hold)")

    def protective_distance(self, robot_speed_mps: float) -> float:
        """S_p for a robot moving at `robot_speed_mps` (ISO/TS 15066 formula 1)."""
        v_r = robot_speed_mps
        s_h = self.person_speed_mps * (self.reaction_s + self.stopping_s)
        s_r = v_r * self.reaction_s
        s_s = v_r * v_r / (2 * self.stop_decel_mps2)
        return s_h + s_r + s_s + self.intrusion_m + self.person_uncertainty_m + self.robot_uncertainty_m

    @property
    def separation_m(self) -> float:
        """The protective separation distance at full speed: inside it, reduced speed."""
        return self.protective_distance(self.robot_speed_mps)

    @property
    def minimum_m(self) -> float:
        """The protective separation distance at reduced speed: inside it, stop."""
        return self.protective_distance(self.robot_speed_mps * self.reduced_speed)


class SafetySettings(BaseModel):
    """The box's supplementary safety functions (not safety-rated; see docs/safety.md)."""

    model_config = ConfigDict(extra="forbid")

    separation: SeparationSettings = Field(default_factory=SeparationSettings)
    motion_timeout_factor: float = Field(
        2.0, ge=1, le=20, description="a motion fails (CobotTimeoutError) after this many times "
        "its time from distance, speed and acceleration, plus `motion_timeout_floor_s`")
    motion_timeout_floor_s: float = Field(
        2.0, ge=0, le=120, description="added to every motion's timeout (gripper, settling)")
    reached_m: float = Field(0.005, gt=0, le=0.1, description="a segment reached its target within this")
    reached_rad: float = Field(
        0.02, gt=0, le=0.5, description="... and its orientation within this angle (1.1 deg)")
