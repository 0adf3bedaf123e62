"""Behaviour-tree execution: action durations and driver choice."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class ActionDurations(BaseModel):
    """How long each cobot action takes (cycles in the simulator, seconds live)."""

    model_config = ConfigDict(extra="forbid")

    move: float = Field(1.0, gt=0, le=3600, description="travel to the lumber stack and back")
    pick: float = Field(1.0, gt=0, le=3600, description="pick one member alone")
    install: float = Field(1.0, gt=0, le=3600, description="place and fasten one member alone")
    co_pick: float = Field(1.0, gt=0, le=3600, description="pick a member together")
    co_install: float = Field(1.0, gt=0, le=3600, description="place a member together")

    def of(self, kind: str) -> float:
        """The duration of one motion kind (move, pick, install, co_pick, co_install)."""
        return float(getattr(self, kind))


class CanSettings(BaseModel):
    """The CAN bus the cobots are on (driver 'can')."""

    model_config = ConfigDict(extra="forbid")

    interface: str = Field("virtual", description="python-can interface: socketcan, virtual, ...")
    channel: str = Field("framewright", description="bus channel, e.g. can0")
    bitrate: int = Field(500_000, ge=10_000, le=1_000_000)
    connect_timeout_s: float = Field(2.0, gt=0, le=60, description="wait for a node's heartbeat")
    reply_timeout_s: float = Field(1.0, gt=0, le=60, description="a command's acknowledgement")


class ExecutionSettings(BaseModel):
    """Behaviour-tree execution: action durations and driver choice."""

    model_config = ConfigDict(extra="forbid")

    driver: Literal["virtual", "can"] = Field("virtual", description="how cobots are reached")
    durations_s: ActionDurations = Field(
        default_factory=lambda: ActionDurations(
            move=6.0, pick=3.0, install=8.0, co_pick=4.0, co_install=10.0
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
    can: CanSettings = Field(default_factory=CanSettings)
