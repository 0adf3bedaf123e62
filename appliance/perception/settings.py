"""Perception tuning (segmentation weights per profile, refinement tolerances)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class PerceptionSettings(BaseModel):
    """Perception tuning (segmentation weights per profile, refinement tolerances)."""

    model_config = ConfigDict(extra="forbid")
