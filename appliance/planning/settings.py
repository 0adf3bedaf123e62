"""Robot team settings: capability profiles C_j and named team presets (configs/teams/)."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from appliance.configfile import CONFIGS_DIR, validate_file
from appliance.design.model import COMPONENT_TYPES
from appliance.errors import BadInputError


class EndEffectorSettings(BaseModel):
    """The tool on the robot's flange and the member types it can grip."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("parallel_gripper", min_length=1, max_length=40, description="tool name")
    handles: list[str] = Field(
        default_factory=lambda: list(COMPONENT_TYPES),
        description="component types this tool can pick and place",
        min_length=1,
    )

    @model_validator(mode="after")
    def _known_types(self) -> EndEffectorSettings:
        unknown = [t for t in self.handles if t not in COMPONENT_TYPES]
        if unknown:
            raise ValueError(f"unknown component type(s) {unknown}; known: {list(COMPONENT_TYPES)}")
        return self


class RobotSettings(BaseModel):
    """One cobot's capability profile C_j: payload, reach from where it stands, end-effector."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(..., min_length=1, max_length=40, description="unique robot name")
    payload_kg: float = Field(..., gt=0, le=100, description="rated payload, kg")
    station_in: list[float] | None = Field(
        None,
        min_length=2,
        max_length=2,
        description="where the robot base stands, [x, y] inches in the design frame",
    )
    reach_in: float | None = Field(
        None,
        gt=0,
        le=2000,
        description="reach radius from station_in, inches; null = reaches the whole table",
    )
    side: str | None = Field(None, max_length=20, description="table side it stands at (display)")
    end_effector: EndEffectorSettings = Field(default_factory=EndEffectorSettings)
    can_node_id: int | None = Field(
        None, ge=1, le=127, description="node id on the CAN bus (driver 'can' only)"
    )

    @model_validator(mode="after")
    def _reach_needs_station(self) -> RobotSettings:
        if self.reach_in is not None and self.station_in is None:
            raise ValueError("reach_in needs station_in (where the robot stands)")
        return self


class TeamSettings(BaseModel):
    """The robot team; the default is the paper's homogeneous team (2 x 11 kg)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field("homogeneous", min_length=1, max_length=40, description="team name")
    robots: list[RobotSettings] = Field(
        default_factory=lambda: [
            RobotSettings(name="cobot_1", payload_kg=11.0),
            RobotSettings(name="cobot_2", payload_kg=11.0),
        ],
        min_length=1,
        max_length=16,
        description="the cobots (at most 16: coalitions are enumerated)",
    )
    person_clearance_in: float = Field(
        12.0, ge=0, le=200, description="a person this close to a member blocks it (inches)"
    )
    zones: dict[str, list[float]] = Field(
        default_factory=dict,
        description="named table zones [x0, y0, x1, y1] inches, for 'person in zone' reports",
    )

    @model_validator(mode="after")
    def _unique_names(self) -> TeamSettings:
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ValueError(f"robot names must be unique: {names}")
        for zone, box in self.zones.items():
            if len(box) != 4 or box[0] > box[2] or box[1] > box[3]:
                raise ValueError(f"zone {zone!r} must be [x0, y0, x1, y1] with x0<=x1, y0<=y1")
        return self


TEAMS_DIR_NAME = "teams"


def team_path(name: str, configs_dir: Path | None = None) -> Path:
    """Where the named team preset lives (configs/teams/<name>.yaml)."""
    return (configs_dir or CONFIGS_DIR) / TEAMS_DIR_NAME / f"{name}.yaml"


def load_team(name_or_path: str | Path, configs_dir: Path | None = None) -> TeamSettings:
    """Load a team preset by name (homogeneous, heterogeneous, scalable) or from a YAML file."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = team_path(str(name_or_path), configs_dir)
        if not path.exists():
            raise BadInputError(path, f"no team preset named {str(name_or_path)!r}")
    return validate_file(TeamSettings, path)
