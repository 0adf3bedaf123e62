"""Robot team settings: capability profiles C_j."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class RobotSettings(BaseModel):
    """One cobot's capability profile."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(..., min_length=1, max_length=40)
    payload_kg: float = Field(..., gt=0, le=100)


class TeamSettings(BaseModel):
    """The robot team; the default is the paper's homogeneous team (2 x 11 kg)."""

    model_config = ConfigDict(extra="forbid")

    robots: list[RobotSettings] = Field(
        default_factory=lambda: [
            RobotSettings(name="cobot_1", payload_kg=11.0),
            RobotSettings(name="cobot_2", payload_kg=11.0),
        ],
        min_length=1,
        max_length=16,
    )
