"""What one member's own depth evidence says: how much of its footprint is seen, how much of
that stands at its top, and whether a higher surface (a layer laid on it) covers it.

Read by the geometric agent (a covered member is unclear, not absent) and by the
reconciliation operator (a covered member is not observable), so it lives with the evidence.
"""

from __future__ import annotations

from appliance.perception.model import ComponentEvidence


def depth_shares(ev: ComponentEvidence) -> tuple[float, float]:
    """(visible share, share of visible pixels at the member's top height)."""
    visible = max(0.0, 1.0 - ev.occluded - ev.no_depth)
    top = ev.at_top / visible if visible > 1e-6 else 0.0
    return visible, min(1.0, top)


def covered(ev: ComponentEvidence, top_in: float | None, margin_in: float = 0.75) -> bool:
    """Whether the footprint's surface stands above the member's top (a layer lies on it)."""
    height = getattr(ev, "height_in", None)
    if top_in is None or height is None:
        return False
    _, top = depth_shares(ev)
    return float(height) > top_in + margin_in and top < 0.5
