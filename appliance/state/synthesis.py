"""State synthesis: Filter agent, Match agent, then the reconciliation operator Gamma_rules.

The result gives every design component a status (installed, uninstalled, or occluded: too
little of its footprint seen to tell, and no rectangle of its own), the paper's match
vocabulary, and the audit of every change reconciliation made.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from appliance.agents.base import AgentChain, AgentInputs
from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.perception.model import Perception
from appliance.state.model import ComponentState, StateResult
from appliance.state.reconcile import LayoutFacts, observe, reconcile
from appliance.state.rules import RuleSet, build_rules
from appliance.state.settings import ReconcileSettings

Mode = Literal["design_aligned", "base"]


def _outside(design: Design, perception: Perception, matched: dict[str, str | None],
             tolerance: float) -> set[str]:
    """Members whose matched rectangle's centre lies outside their footprint (+ tolerance)."""
    centers = {r.id: r.center for r in perception.rectangles}
    out = set()
    for c in design.components:
        rid = matched.get(c.component_id)
        if rid is None or rid not in centers:
            continue
        x, y = centers[rid]
        x0, y0, x1, y1 = c.geometry.bounding_box
        if not (x0 - tolerance <= x <= x1 + tolerance and y0 - tolerance <= y <= y1 + tolerance):
            out.add(c.component_id)
    return out


def _placement(ev: object) -> dict:
    """Optional state.json keys: how the member lies (perception's registration)."""
    status = getattr(ev, "placement", None)
    if status not in ("on_footprint", "misplaced"):
        return {}
    return {"placement": status, "offset_in": getattr(ev, "offset_in", None),
            "angle_deg": getattr(ev, "angle_deg", None)}


def hidden_share(ev: object) -> float | None:
    """The share of a member's footprint not seen (nearer the camera than its top, or
    without depth); None without evidence."""
    if ev is None or getattr(ev, "pixels", 0) <= 0:
        return None
    return min(1.0, float(getattr(ev, "occluded", 0.0)) + float(getattr(ev, "no_depth", 0.0)))


def too_hidden(ev: object, own_rectangle: bool, seen_absent: bool, below: float) -> bool:
    """Whether a member is reported ``occluded``: less than ``below`` of its footprint seen,
    and neither a rectangle of its own (installed) nor decisive evidence of its own that it
    is absent (a board lying off its mark, depth below its top). Inference from the members
    around it (a header seen above a trimmer) is not evidence of its own."""
    hidden = hidden_share(ev)
    if hidden is None or 1.0 - hidden >= below:
        return False
    return not own_rectangle and not seen_absent


def _hidden(rules: RuleSet, rec: Any, claimed: set[str], decisions: dict, evidence: dict,
            obs: dict, settings: ReconcileSettings) -> set[str]:
    """The members reported ``occluded`` (:func:`too_hidden`). A lower layer under a layer
    of its own group that is seen (multi-layer inference) is hidden by design, not by
    the crew: it stays inferred unless every layer of its group is occluded too."""
    below = settings.evidence.occluded_below
    out = set()
    for cid in rules.ids:
        own = cid in claimed and cid in rec.installed and decisions[cid].matched_to is not None
        if too_hidden(evidence.get(cid), own, obs[cid].absent and obs[cid].observable, below):
            out.add(cid)
    for cid in sorted(out):
        group = rules.group_of(cid)
        if rec.inferred.get(cid) == "multi_layer_inference" and group and any(
                m in rec.installed and m not in out for m in rules.layer_groups[group] if m != cid):
            out.discard(cid)
    return out


def synthesize(design: Design, frame: Frame | None, perception: Perception, chain: AgentChain,
               use_filter: bool = True, mode: Mode = "design_aligned",
               settings: ReconcileSettings | None = None, rules: RuleSet | None = None,
               design_image: np.ndarray | None = None,
               perception_image: np.ndarray | None = None) -> StateResult:
    """The verified state of one frame (paper Sec. III-C: agents, then Gamma_rules)."""
    settings = settings or ReconcileSettings()
    rules = rules or build_rules(design)
    if mode == "base":  # the raw frame instead of the design-aligned representation
        perception_image = frame.color if frame is not None else perception_image
        perception = perception.model_copy(update={"rectangles": [], "evidence": []})
    inputs = AgentInputs(design=design, perception=perception, frame=frame,
                         design_image=design_image, perception_image=perception_image, mode=mode)
    retained: set[str] | None = None
    filter_backend = None
    if use_filter and mode == "design_aligned":
        freply, filter_backend = chain.filter(inputs)
        retained = set(freply.filtered_rectangles)
        kept = [r for r in perception.rectangles if r.id in retained]
        inputs = AgentInputs(design=design, perception=perception.model_copy(
            update={"rectangles": kept}), frame=frame, design_image=design_image,
            perception_image=perception_image, mode=mode)
    reply, backend = chain.match(inputs)
    decisions = {m.component_id: m for m in reply.component_matches}
    evidence = {e.component_id: e for e in perception.evidence}
    tops = {c.component_id: float(c.geometry.z_range[1]) for c in design.components}
    sunken: set[str] = set()
    if frame is not None and mode == "design_aligned":
        from appliance.agents.geometric.evidence import (
            placed_corners,
            registered,
            small_member_evidence,
            width_profiles,
        )

        placed = placed_corners(perception.evidence)
        sunken = {cid for cid, prof in width_profiles(frame, design, placed=placed).items()
                  if prof.sunken() and not registered(evidence.get(cid))}
        evidence = {e.component_id: e for e in small_member_evidence(
            frame, design, list(evidence.values()))}
    obs = {cid: observe(decisions[cid], evidence.get(cid), settings.evidence, tops[cid],
                        sunken=cid in sunken) for cid in rules.ids}
    matched = {cid: m.matched_to for cid, m in decisions.items()}
    facts = LayoutFacts(matched_to=matched, retained=retained,
                        outside_footprint=_outside(design, perception, matched,
                                                   settings.layout_tolerance_in))
    claimed = {cid for cid, o in obs.items() if o.present}
    rec = reconcile(rules, claimed, obs, facts, prune_isolated=settings.prune_isolated,
                    sibling_completion=settings.sibling_completion)
    hidden = _hidden(rules, rec, claimed, decisions, evidence, obs, settings)
    components = []
    for c in design.components:
        cid = c.component_id
        m = decisions[cid]
        installed = cid in rec.installed
        status, inference, reason = m.match_status, m.inference_type, m.reason
        if installed and cid not in claimed:
            status, inference = "inferred_installed", rec.inferred.get(cid)
            reason = rec.reasons.get(cid, reason)
        elif not installed and cid in claimed:
            status, inference = "not_matched", None
            reason = f"removed by reconciliation: {rec.reasons.get(cid, '')}"
        elif not installed and status == "inferred_installed":
            status, inference = "not_matched", None
        verdict = "installed" if installed else "uninstalled"
        if cid in hidden:
            verdict, status, inference = "occluded", "unclear", None
            reason = f"occluded: {obs[cid].note or 'too little of it seen'}"
        components.append(ComponentState(
            component_id=cid, type=c.type, bounding_box=list(c.geometry.bounding_box),
            status=verdict, match_status=status,
            matched_to=m.matched_to if verdict == "installed" else None, inference_type=inference,
            reason=reason[:400], **_placement(evidence.get(cid))))
    result = StateResult(
        design=design.frame_id,
        installed=[c.component_id for c in components if c.status == "installed"],
        uninstalled=[c.component_id for c in components if c.status == "uninstalled"],
        components=components, audit=rec.audit, backend=backend)
    extra = {"mode": mode, "use_filter": bool(use_filter and mode == "design_aligned"),
             "filter_backend": filter_backend, "conflicts": rec.conflicts,
             "filtered_rectangles": sorted(set(reply.filtered_rectangles)
                                           | ({r.id for r in perception.rectangles} - retained
                                              if retained is not None else set()))}
    for key, value in extra.items():
        setattr(result, key, value)
    return result
