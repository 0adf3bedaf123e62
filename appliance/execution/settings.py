"""Behaviour-tree execution: action durations and driver choice."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class ExecutionSettings(BaseModel):
    """Behaviour-tree execution: action durations and driver choice."""

    model_config = ConfigDict(extra="forbid")
