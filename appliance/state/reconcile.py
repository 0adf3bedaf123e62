"""The reconciliation operator Gamma_rules (paper Sec. III-C-4 and Sec. IV-C).

Gamma maps the agent's raw installed set I (the complement of U_raw) and each component's
*own* direct evidence to the verified installed set, in the paper's two steps:

1. pruning (structural consistency, adjacency refinement, the Filter agent's verdict):
   a claimed member whose own evidence is not decisive is removed when its footprint
   shows it absent, when a predecessor is *seen* absent, when its matched rectangle was
   rejected by the Filter agent or lies outside its footprint, or when every neighbour of it
   is seen missing (an isolated detection in clutter);
2. completion, iterated to a fixpoint: multi-layer inference, dependency inference (a header
   implies its opening's framing when the opening is anchored), support-dependency
   completion (an installed member's prerequisites), and adjacency completion (an
   unobservable opening member whose siblings are all in). No completion ever adds a member
   whose own footprint shows it absent ("no contradictory evidence"): a visible empty slot
   (unoccluded, the table seen on most of it) beats every inference, and the audit records
   the rule that lost (``EVIDENCE_WINS``, action ``not_added``).

Design choice for out-of-order work: direct, decisive evidence always wins over the rules.
A crew may set a header before its trimmers; the physical state then violates A^dk, and the
operator keeps both what it sees and what it sees missing, and reports the violation in
``conflicts`` instead of deleting a member that is clearly there. Pruning removes only
members that are weakly evidenced, and only because of predecessors seen *absent*, never
because a predecessor is merely occluded.

The pruning criteria depend on evidence only and completion is monotone, so Gamma is
idempotent and independent of the order in which components are listed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from appliance.agents.schemas import INSTALLED_STATUSES, ComponentMatch, InferenceType
from appliance.perception.coverage import covered, depth_shares
from appliance.perception.model import ComponentEvidence
from appliance.state.model import AuditEntry
from appliance.state.rules import RuleSet
from appliance.state.settings import EvidenceSettings

DIRECT_STATUSES = INSTALLED_STATUSES - {"inferred_installed"}


@dataclass(frozen=True)
class Observation:
    """What is directly known about one component in this frame (never changed by Gamma)."""

    present: bool = False  # the agent matched it to something it saw
    strong: bool = False  # decisive evidence that it is there
    absent: bool = False  # decisive evidence that it is not there
    observable: bool = True  # enough of its footprint is visible to judge
    note: str = ""
    empty: bool = False  # its unoccluded footprint shows the table: a visible empty slot


def observe(match: ComponentMatch, ev: ComponentEvidence | None,
            settings: EvidenceSettings, top_in: float | None = None,
            sunken: bool = False) -> Observation:
    """Combine the agent's decision with the component's own depth evidence.

    ``sunken``: the height profile across the member's width shows no top surface there
    (measured from the raw depth), which is decisive absence whatever the pixel shares say.
    """
    present = match.match_status in DIRECT_STATUSES
    if match.match_status == "misplaced":  # a board lies there, but not where it belongs
        return Observation(False, False, True, True, f"misplaced: {match.reason}"[:200])
    if sunken:
        return Observation(present, False, True, True, "depth across its width is below its top")
    if ev is None or ev.pixels <= 0:
        strong = match.match_status == "matched_with_high_confidence"
        absent = match.match_status == "not_matched"
        observable = match.match_status != "unclear"
        return Observation(present, strong, absent and not strong, observable, "no depth evidence")
    visible, top = depth_shares(ev)
    observable = visible >= settings.min_visible and ev.pixels * visible >= settings.min_pixels
    note = f"visible {visible:.0%}, at top {top:.0%}, occluded {ev.occluded:.0%}"
    if observable and covered(ev, top_in):
        observable, note = False, f"covered: surface at {getattr(ev, 'height_in', None)} in, above its top; {note}"
    if not observable:
        return Observation(present, False, False, False, note)
    strong = top >= settings.present_strong
    empty = not strong and empty_slot(ev, settings)
    if empty:
        note = f"empty slot: table on {ev.at_table / visible:.0%} of its visible footprint; {note}"
    absent = top <= settings.absent_strong or empty
    return Observation(present, strong, absent, True, note, empty)


def empty_slot(ev: ComponentEvidence, settings: EvidenceSettings) -> bool:
    """Whether the footprint, barely occluded, shows the table on most of what is visible."""
    visible, top = depth_shares(ev)
    if visible <= 1e-6 or ev.occluded > settings.empty_max_occluded:
        return False
    return top <= settings.empty_max_top and ev.at_table / visible >= settings.empty_table_share


@dataclass
class Reconciliation:
    """Gamma's result: the verified installed set and how it was reached."""

    installed: set[str]
    audit: list[AuditEntry] = field(default_factory=list)
    inferred: dict[str, InferenceType] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)  # id -> why it was added / removed
    conflicts: list[dict[str, str]] = field(default_factory=list)


@dataclass
class LayoutFacts:
    """Per-component facts from the agent's reply that pruning checks."""

    matched_to: Mapping[str, str | None] = field(default_factory=dict)
    retained: set[str] | None = None  # Filter agent's retained rectangles (None: no filter)
    outside_footprint: set[str] = field(default_factory=set)  # matched rect lies elsewhere


def _prune_reason(cid: str, rules: RuleSet, obs: Mapping[str, Observation],
                  facts: LayoutFacts, prune_isolated: bool) -> tuple[str, str] | None:
    """Why a claimed member must go (code, evidence), from evidence only; None keeps it."""
    o = obs[cid]
    if o.absent:
        return "PRUNE_CONTRADICTED", f"its own footprint shows it absent ({o.note})"
    if o.strong:
        return None
    rect = facts.matched_to.get(cid)
    if rect is not None and facts.retained is not None and rect not in facts.retained:
        return "PRUNE_FILTERED", f"matched rectangle {rect} was rejected by the Filter agent"
    if cid in facts.outside_footprint:
        return "PRUNE_LAYOUT", f"matched rectangle {rect} lies outside its design footprint"
    missing = sorted(p for p in rules.prerequisites[cid] if obs[p].absent)
    if missing:
        return "PRUNE_PREDECESSOR", f"predecessor {missing[0]} is seen absent, own evidence weak"
    near = rules.neighbours[cid]
    if prune_isolated and near and not any(
            obs[n].present or obs[n].strong or not obs[n].observable for n in near):
        return "PRUNE_ISOLATED", "every neighbouring member is seen missing; isolated detection"
    return None


#: a completion rule's addition: (audit code, inference_type, evidence)
Completion = tuple[str, InferenceType, str]


def _completion(cid: str, current: set[str], kept: set[str], rules: RuleSet,
                obs: Mapping[str, Observation], siblings: bool) -> Completion | None:
    """The first completion rule that adds ``cid`` (code, inference_type, evidence)."""
    group = rules.group_of(cid)
    if group:
        others = sorted(m for m in rules.layer_groups[group] if m != cid and m in current)
        if others:
            return "ADD_MULTI_LAYER", "multi_layer_inference", f"layer {others[0]} of {group} is in"
    opening = rules.opening_of.get(cid)
    if opening:
        members = rules.openings.get(opening, ())
        for rule in rules.dependency_rules:
            if rules.types[cid] not in rule.implies:
                continue
            for h in members:
                if rules.types[h] != rule.trigger or h not in kept or not obs[h].present:
                    continue
                anchored = obs[h].strong or any(
                    m in current and m != h and rules.types[m] in rule.anchor_types
                    for m in members)
                if anchored:
                    return rule.code, "dependency_inference", f"{h} detected, {opening} anchored"
    needers = sorted(d for d in rules.dependents[cid] if d in current)
    if needers:
        return "ADD_SUPPORT", "dependency_inference", f"{needers[0]} is installed and requires it"
    if siblings and opening and not obs[cid].observable:
        pre = rules.prerequisites[cid]
        same = [m for m in rules.openings.get(opening, ())
                if m != cid and rules.types[m] == rules.types[cid]]
        if same and pre and pre <= current and all(m in current for m in same):
            return "ADD_ADJACENCY", "dependency_inference", "occluded; its siblings and supports are in"
    return None


def reconcile(rules: RuleSet, claimed: Iterable[str], obs: Mapping[str, Observation],
              facts: LayoutFacts | None = None, prune_isolated: bool = True,
              sibling_completion: bool = True) -> Reconciliation:
    """Gamma_rules: the verified installed set from the raw claimed set and the evidence."""
    facts = facts or LayoutFacts()
    claimed_set = {c for c in claimed if c in obs}
    result = Reconciliation(installed=set())
    kept: set[str] = set()
    for cid in sorted(claimed_set):
        why = _prune_reason(cid, rules, obs, facts, prune_isolated)
        if why is None:
            kept.add(cid)
        else:
            result.reasons[cid] = why[1]
            result.audit.append(AuditEntry(code=why[0], component_id=cid, action="removed",
                                           evidence=why[1]))
    current = set(kept)
    added: dict[str, Completion] = {}
    while True:  # rounds of a monotone completion: the least fixpoint, in any listing order
        round_adds: dict[str, Completion] = {}
        for cid in sorted(rules.ids):
            if cid in current or obs[cid].absent:
                continue
            how = _completion(cid, current, kept, rules, obs, sibling_completion)
            if how is not None:
                round_adds[cid] = how
        if not round_adds:
            break
        added.update(round_adds)
        current.update(round_adds)
    for cid in sorted(added):
        code, kind, evidence = added[cid]
        result.inferred[cid] = kind
        if cid in claimed_set:  # pruned, then re-established by a rule: not a net change
            result.reasons[cid] = f"{result.reasons.get(cid, '')}; kept: {evidence}"
            result.audit = [a for a in result.audit if a.component_id != cid]
            continue
        result.reasons[cid] = evidence
        result.audit.append(AuditEntry(code=code, component_id=cid, action="added",
                                       evidence=f"{evidence}; {obs[cid].note}"))
    result.installed = current
    for cid in sorted(rules.ids):  # direct evidence that won over a rule: say so
        if cid in current or not obs[cid].absent:
            continue
        how = _completion(cid, current, kept, rules, obs, sibling_completion)
        if how is not None:
            result.audit.append(AuditEntry(
                code="EVIDENCE_WINS", component_id=cid, action="not_added",
                evidence=f"{how[0]} would add it ({how[2]}); its own footprint shows it "
                         f"absent, which wins: {obs[cid].note or 'seen absent'}"))
    for cid in sorted(current):
        for p in sorted(rules.prerequisites[cid] - current):
            result.conflicts.append({"code": "OUT_OF_ORDER", "component_id": cid, "missing": p,
                                     "evidence": f"{cid} is seen installed, {p} is seen absent"})
    return result
