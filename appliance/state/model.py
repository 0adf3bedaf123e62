"""The verified state (state.json, contracts.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from appliance.agents.schemas import InferenceType, MatchStatus


class ComponentState(BaseModel):
    model_config = ConfigDict(extra="allow")

    component_id: str
    type: str
    bounding_box: list[float]
    status: Literal["installed", "uninstalled", "occluded"]
    match_status: MatchStatus
    matched_to: str | None = None
    inference_type: InferenceType | None = None
    reason: str = ""


class AuditEntry(BaseModel):
    """One change made by reconciliation: which rule, which component, on what evidence."""

    model_config = ConfigDict(extra="forbid")

    code: str
    component_id: str
    action: Literal["added", "removed", "not_added"]  # not_added: a rule lost to evidence
    evidence: str


class StateResult(BaseModel):
    model_config = ConfigDict(extra="allow")

    design: str
    installed: list[str]
    uninstalled: list[str]
    components: list[ComponentState]
    audit: list[AuditEntry] = Field(default_factory=list)
    backend: str | None = None

    def known_installed(self) -> list[str]:
        """``installed`` plus the occluded members last known installed: what a planner
        may build on (a member hidden under a person has not gone)."""
        return self.installed + [c.component_id for c in self.components
                                 if c.status == "occluded" and getattr(c, "last_known", None)
                                 == "installed"]

    def occluded(self) -> list[str]:
        """The members too little seen in this frame to tell (in neither list)."""
        return [c.component_id for c in self.components if c.status == "occluded"]

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.model_dump(mode="json"), indent=1) + "\n")
