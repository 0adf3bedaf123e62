"""JSON schemas of the Match and Filter agents' replies (paper Appendix A), as pydantic models.

Every reply from every back-end is validated with these, whatever the back-end claims.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

MatchStatus = Literal[
    "matched_with_high_confidence",
    "partial_match",
    "uncertain_merge",
    "not_matched",
    "unclear",
    "inferred_installed",
    "misplaced",  # a board lies there, far outside a crew's placement tolerance: not installed
]
InferenceType = Literal["dependency_inference", "multi_layer_inference"]

#: match statuses that count as "installed"
INSTALLED_STATUSES = frozenset(
    {"matched_with_high_confidence", "partial_match", "uncertain_merge", "inferred_installed"}
)


class ComponentMatch(BaseModel):
    """The Match agent's decision for one design component."""

    model_config = ConfigDict(extra="forbid")

    component_id: str
    match_status: MatchStatus
    matched_to: str | None = Field(None, pattern=r"^P\d+$")
    design_rectangle_id: str | None = None
    inference_type: InferenceType | None = None
    reason: str = Field("", max_length=400)


class MatchReply(BaseModel):
    """Match agent reply: excluded rectangle ids and one decision per component."""

    model_config = ConfigDict(extra="forbid")

    filtered_rectangles: list[str] = Field(default_factory=list)
    component_matches: list[ComponentMatch]


class FilterReply(BaseModel):
    """Filter agent reply: the ids of the rectangles it retains."""

    model_config = ConfigDict(extra="forbid")

    filtered_rectangles: list[str]
