"""The `geometric` agent back-end: deterministic, offline Match and Filter agents.

Design-aligned mode (the paper's M and M+F): the Filter agent drops rectangles that cannot
be installed members (filter), the Match agent assigns rectangles to design
members stage by stage and weighs each against the member's own depth evidence
(match). Base mode: only the raw RGB frame is used (base); the
rectangles and the perception evidence are deliberately ignored.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field

from appliance.agents.base import AgentBackend, AgentInputs
from appliance.agents.geometric.base import base_match
from appliance.agents.geometric.evidence import (
    core_heights,
    placed_corners,
    small_member_evidence,
    width_profiles,
)
from appliance.agents.geometric.filter import FilterParams, filter_rectangles
from appliance.agents.geometric.match import MatchParams, match_components
from appliance.agents.schemas import FilterReply, MatchReply


class GeometricParams(BaseModel):
    """All thresholds of the geometric agent."""

    model_config = ConfigDict(extra="forbid")

    filter: FilterParams = Field(default_factory=FilterParams)
    match: MatchParams = Field(default_factory=MatchParams)
    base_lumber_share: float = Field(
        0.6, ge=0, le=1, description="Base mode: lumber-coloured share that counts as installed")


class GeometricBackend(AgentBackend):
    """Deterministic Match and Filter agents from geometry and depth evidence."""

    name: ClassVar[str] = "geometric"

    def __init__(self, settings: Any = None, params: GeometricParams | None = None) -> None:
        self.settings = settings
        self.params = params or GeometricParams.model_validate(
            getattr(settings, "params", None) or {})
        self.last_rejections: dict[str, str] = {}

    def filter(self, inputs: AgentInputs) -> FilterReply:
        """Retained rectangles; why each other one was rejected is kept in last_rejections."""
        rects = inputs.perception.rectangles
        if inputs.mode == "base":
            return FilterReply(filtered_rectangles=[r.id for r in rects])
        retained, rejected = filter_rectangles(inputs.design, rects, inputs.frame,
                                               self.params.filter)
        self.last_rejections = rejected
        return FilterReply(filtered_rectangles=retained)

    def match(self, inputs: AgentInputs) -> MatchReply:
        """One decision per design component (paper vocabulary)."""
        if inputs.mode == "base":
            return base_match(inputs.design, inputs.frame, self.params.base_lumber_share)
        rects = inputs.perception.rectangles
        # Appendix A 3.1 preprocessing: position and plausibility only (no scene/depth checks)
        kept, dropped = filter_rectangles(inputs.design, rects, None, self.params.filter,
                                          use_depth=False)
        keep = set(kept)
        frame = inputs.frame
        evidence = inputs.perception.evidence
        placed = placed_corners(evidence)
        profiles = width_profiles(frame, inputs.design, placed=placed) if frame is not None else None
        cores = core_heights(frame, inputs.design, placed=placed) if frame is not None else None
        if frame is not None:
            evidence = small_member_evidence(frame, inputs.design, evidence)
        return match_components(inputs.design, [r for r in rects if r.id in keep],
                                evidence, self.params.match,
                                excluded=sorted(dropped), profiles=profiles, cores=cores)
