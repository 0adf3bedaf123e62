"""Agent back-ends, tried in order."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class AgentsSettings(BaseModel):
    """Agent back-ends, tried in order."""

    model_config = ConfigDict(extra="forbid")
