"""The daemon: loop rate, HTTP, store, LED."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class ServiceSettings(BaseModel):
    """The daemon: loop rate, HTTP, store, LED."""

    model_config = ConfigDict(extra="forbid")
