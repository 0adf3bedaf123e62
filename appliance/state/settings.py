"""State synthesis settings: evidence thresholds of the reconciliation and temporal fusion."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class EvidenceSettings(BaseModel):
    """How a component's own depth evidence is read (shares of its footprint's pixels)."""

    model_config = ConfigDict(extra="forbid", title="Evidence thresholds")

    min_visible: float = Field(
        0.2, ge=0.0, le=1.0,
        description="share of the footprint with valid, unoccluded depth needed to observe it",
    )
    min_pixels: int = Field(12, ge=1, le=100000, description="fewer footprint pixels: unobservable")
    present_strong: float = Field(
        0.7, ge=0.0, le=1.0,
        description="share of visible pixels at the member's top height that proves it is there",
    )
    absent_strong: float = Field(
        0.2, ge=0.0, le=1.0,
        description="at most this share at the top height (with enough visible) proves it absent",
    )
    empty_table_share: float = Field(
        0.6, ge=0.0, le=1.0,
        description="visible share at table height that makes an unoccluded footprint an empty slot",
    )
    empty_max_top: float = Field(
        0.5, ge=0.0, le=1.0, description="an empty slot has at most this visible share at the top")
    empty_max_occluded: float = Field(
        0.1, ge=0.0, le=1.0, description="an empty slot is occluded at most this much")
    occluded_below: float = Field(
        0.4, ge=0.0, le=1.0,
        description="a member with less of its footprint visible than this and no rectangle of "
                    "its own is reported occluded (neither installed nor uninstalled)")


class ReconcileSettings(BaseModel):
    """The reconciliation operator (Gamma_rules)."""

    model_config = ConfigDict(extra="forbid", title="Reconciliation")

    evidence: EvidenceSettings = Field(default_factory=EvidenceSettings)
    layout_tolerance_in: float = Field(
        3.0, ge=0.0, le=48.0,
        description="a matched rectangle's centre this far outside the footprint contradicts it",
    )
    prune_isolated: bool = Field(True, description="remove weakly seen members with no neighbour")
    sibling_completion: bool = Field(
        True, description="add an unobservable opening member whose same-type siblings are all in"
    )


class FusionSettings(BaseModel):
    """Temporal fusion across frames (hysteresis)."""

    model_config = ConfigDict(extra="forbid", title="Temporal fusion")

    frames_to_install: int = Field(
        2, ge=1, le=100, description="consecutive frames seeing a member before it counts installed"
    )
    frames_to_remove: int = Field(
        3, ge=1, le=100, description="consecutive frames missing a member before it counts removed"
    )
    occluded_share: float = Field(
        0.6, ge=0.0, le=1.0,
        description="a footprint occluded (or without depth) this much keeps its last known state",
    )


class StateSettings(BaseModel):
    """State synthesis: reconciliation and fusion."""

    model_config = ConfigDict(extra="forbid", title="State synthesis")

    reconcile: ReconcileSettings = Field(default_factory=ReconcileSettings)
    fusion: FusionSettings = Field(default_factory=FusionSettings)
