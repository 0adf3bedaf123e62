"""A visible empty slot beats an inference: dependency rules never fill an empty footprint."""

from __future__ import annotations

import numpy as np

from appliance.agents.schemas import ComponentMatch
from appliance.perception.model import ComponentEvidence
from appliance.state.reconcile import observe, reconcile
from appliance.state.rules import build_rules
from appliance.state.settings import EvidenceSettings
from tests.fixtures.reference_frame import KINGS, TRIMMERS, provisional_design
from tests.state.synthetic import with_openings

DESIGN = with_openings(provisional_design())
RULES = build_rules(DESIGN)
SETTINGS = EvidenceSettings()
TRIMMER = "window_1_trimmer_left_2"


def _ev(cid: str, at_top: float, at_table: float, occluded: float = 0.0,
        no_depth: float = 0.0) -> ComponentEvidence:
    return ComponentEvidence(component_id=cid, pixels=400, at_top=at_top, at_table=at_table,
                             occluded=occluded, no_depth=no_depth, lumber_color=0.5)


def _match(cid: str, status: str) -> ComponentMatch:
    return ComponentMatch(component_id=cid, match_status=status)  # type: ignore[arg-type]


def _observations(trimmer_ev: ComponentEvidence) -> dict:
    """Header (both layers), kings, sill and the other trimmers seen; one trimmer as given."""
    seen = _ev("x", 0.95, 0.0)
    absent = _ev("x", 0.0, 0.95)
    seen_ids = {"bottom_plate", "window_1_header_layer_1", "window_1_header_layer_2",
                "window_1_sill_plate", *KINGS, *(t for t in TRIMMERS if t != TRIMMER)}
    obs = {}
    for cid in RULES.ids:
        if cid == TRIMMER:
            obs[cid] = observe(_match(cid, "not_matched"), trimmer_ev, SETTINGS, 1.5)
        elif cid in seen_ids:
            obs[cid] = observe(_match(cid, "matched_with_high_confidence"), seen, SETTINGS, 1.5)
        else:
            obs[cid] = observe(_match(cid, "not_matched"), absent, SETTINGS, 1.5)
    return obs


def test_empty_unoccluded_trimmer_is_not_inferred_from_its_header():
    # A neighbour's side face puts a third of the slot near the top height: not "absent" by
    # the top share alone, but the table shows on most of it and nothing covers it.
    obs = _observations(_ev(TRIMMER, 0.3, 0.65))
    assert obs[TRIMMER].empty and obs[TRIMMER].absent
    rec = reconcile(RULES, {c for c, o in obs.items() if o.present}, obs)
    assert TRIMMER not in rec.installed
    entry = next(a for a in rec.audit if a.component_id == TRIMMER)
    assert entry.action == "not_added" and entry.code == "EVIDENCE_WINS"
    assert "DEP_HEADER_FRAMING" in entry.evidence or "ADD_SUPPORT" in entry.evidence
    assert "empty slot" in entry.evidence
    assert any(c["missing"] == TRIMMER for c in rec.conflicts)  # header without its trimmer


def test_occluded_trimmer_is_still_inferred_from_its_header():
    obs = _observations(_ev(TRIMMER, 0.0, 0.05, occluded=0.9))
    assert not obs[TRIMMER].empty and not obs[TRIMMER].observable
    rec = reconcile(RULES, {c for c, o in obs.items() if o.present}, obs)
    assert TRIMMER in rec.installed
    assert rec.inferred[TRIMMER] == "dependency_inference"
    assert not [a for a in rec.audit if a.action == "not_added" and a.component_id == TRIMMER]


def test_partly_occluded_or_half_seen_slot_is_not_called_empty():
    assert not observe(_match(TRIMMER, "not_matched"), _ev(TRIMMER, 0.3, 0.5, occluded=0.3),
                       SETTINGS, 1.5).empty
    assert not observe(_match(TRIMMER, "partial_match"), _ev(TRIMMER, 0.55, 0.4),
                       SETTINGS, 1.5).empty
    rng = np.random.default_rng(0)
    for _ in range(200):  # a member seen at its top is never an empty slot
        top = rng.uniform(0.7, 1.0)
        ev = _ev(TRIMMER, top, rng.uniform(0, 1 - top), occluded=rng.uniform(0, 0.1))
        assert not observe(_match(TRIMMER, "partial_match"), ev, SETTINGS, 1.5).empty
