"""The reconciliation operator Gamma_rules: rules hold, idempotent, order-free, audited."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from appliance.design.model import Design
from appliance.state.reconcile import Observation, reconcile
from appliance.state.rules import build_rules
from tests.fixtures.reference_frame import CRIPPLES_UP, HEADERS, KINGS, TRIMMERS, provisional_design
from tests.state.synthetic import with_openings

DESIGN = with_openings(provisional_design())
RULES = build_rules(DESIGN)
IDS = DESIGN.ids()

SEEN = Observation(present=True, strong=True, absent=False, observable=True)
WEAK = Observation(present=True, strong=False, absent=False, observable=True)
ABSENT = Observation(present=False, strong=False, absent=True, observable=True)
UNSURE = Observation(present=False, strong=False, absent=False, observable=True)
HIDDEN = Observation(present=False, strong=False, absent=False, observable=False)
KINDS = {"seen": SEEN, "weak": WEAK, "absent": ABSENT, "unsure": UNSURE, "hidden": HIDDEN}

observations = st.fixed_dictionaries({cid: st.sampled_from(list(KINDS.values())) for cid in IDS})


def _claimed(obs):
    return {c for c, o in obs.items() if o.present}


def _obs(**kinds: str) -> dict[str, Observation]:
    """Every member absent unless named: name=kind."""
    out = {cid: ABSENT for cid in IDS}
    for cid, kind in kinds.items():
        out[cid] = KINDS[kind]
    return out


def _assert_rules_hold(obs, installed):
    for cid in installed:
        assert not obs[cid].absent, f"{cid} installed against its own evidence"
        for p in RULES.prerequisites[cid]:
            assert p in installed or obs[p].absent, f"{cid} in without {p}"
    for members in RULES.layer_groups.values():
        if any(m in installed for m in members):
            assert all(m in installed or obs[m].absent for m in members)
    for cid in _claimed(obs) - installed:
        assert not obs[cid].strong, f"strongly seen {cid} was removed"


@settings(max_examples=150, deadline=None)
@given(observations)
def test_result_satisfies_every_rule(obs):
    rec = reconcile(RULES, _claimed(obs), obs)
    _assert_rules_hold(obs, rec.installed)


@settings(max_examples=150, deadline=None)
@given(observations)
def test_reconciliation_is_idempotent(obs):
    once = reconcile(RULES, _claimed(obs), obs)
    twice = reconcile(RULES, once.installed, obs)
    assert twice.installed == once.installed
    assert not [a for a in twice.audit if a.action == "added"]


@settings(max_examples=60, deadline=None)
@given(observations, st.randoms(use_true_random=False))
def test_result_does_not_depend_on_component_order(obs, rnd):
    data = DESIGN.model_dump(mode="json")
    rnd.shuffle(data["components"])
    rules = build_rules(Design.model_validate(data))
    a = reconcile(RULES, _claimed(obs), obs)
    b = reconcile(rules, sorted(_claimed(obs), reverse=True), obs)
    assert a.installed == b.installed
    key = lambda e: (e.component_id, e.action, e.code)  # noqa: E731
    assert sorted(a.audit, key=key) == sorted(b.audit, key=key)


@settings(max_examples=100, deadline=None)
@given(observations)
def test_every_change_is_audited(obs):
    claimed = _claimed(obs)
    rec = reconcile(RULES, claimed, obs)
    added = {a.component_id for a in rec.audit if a.action == "added"}
    removed = {a.component_id for a in rec.audit if a.action == "removed"}
    assert added == rec.installed - claimed
    assert removed == claimed - rec.installed
    assert all(a.code and a.evidence for a in rec.audit)


def test_header_detected_implies_king_studs_and_trimmers_when_anchored():
    obs = _obs(bottom_plate="seen", window_1_header_layer_2="seen",
               window_1_sill_plate="seen",
               **{c: "hidden" for c in KINGS + TRIMMERS + ["window_1_header_layer_1"]})
    rec = reconcile(RULES, _claimed(obs), obs)
    assert set(KINGS + TRIMMERS + HEADERS) <= rec.installed
    kinds = {a.component_id: a.code for a in rec.audit if a.action == "added"}
    assert kinds["window_1_header_layer_1"] == "ADD_MULTI_LAYER"
    assert rec.inferred["window_1_header_layer_1"] == "multi_layer_inference"
    assert rec.inferred["window_1_trimmer_left_2"] == "dependency_inference"


def test_header_does_not_imply_framing_seen_absent():
    obs = _obs(bottom_plate="seen", window_1_header_layer_2="seen",
               window_1_header_layer_1="hidden", window_1_king_stud_left="seen",
               window_1_trimmer_left_1="seen", window_1_trimmer_left_2="seen")
    rec = reconcile(RULES, _claimed(obs), obs)
    assert "window_1_trimmer_right_1" not in rec.installed  # seen absent: contradicts
    assert "window_1_header_layer_2" in rec.installed  # out of order, but clearly there
    assert any(c["missing"] == "window_1_trimmer_right_1" for c in rec.conflicts)


def test_pruning_keeps_a_member_whose_prerequisite_is_only_occluded():
    obs = _obs(bottom_plate="hidden", stud_4="weak", stud_5="seen")
    rec = reconcile(RULES, _claimed(obs), obs)
    assert {"stud_4", "stud_5", "bottom_plate"} <= rec.installed
    assert next(a for a in rec.audit if a.component_id == "bottom_plate").code == "ADD_SUPPORT"


def test_weak_member_whose_predecessor_is_seen_absent_is_pruned():
    obs = _obs(bottom_plate="seen", window_1_header_layer_1="weak")
    rec = reconcile(RULES, _claimed(obs), obs)
    assert "window_1_header_layer_1" not in rec.installed
    audit = {a.component_id: a for a in rec.audit}
    assert audit["window_1_header_layer_1"].code == "PRUNE_PREDECESSOR"
    assert audit["window_1_header_layer_1"].action == "removed"


def test_isolated_weak_stud_in_clutter_is_removed():
    obs = {cid: UNSURE for cid in IDS}
    obs["stud_7"] = WEAK
    rec = reconcile(RULES, _claimed(obs), obs)
    assert rec.installed == set()
    assert rec.audit[0].code == "PRUNE_ISOLATED"


def test_installed_top_plate_completes_its_occluded_cripples():
    seen = {c: "seen" for c in IDS if c not in CRIPPLES_UP}
    obs = _obs(**seen, **{c: "hidden" for c in CRIPPLES_UP})
    rec = reconcile(RULES, _claimed(obs), obs)
    assert rec.installed == set(IDS)


@pytest.mark.parametrize("kind", ["weak", "seen"])
def test_member_seen_absent_is_never_added(kind):
    obs = _obs(top_plate_layer_1=kind, **{c: "seen" for c in IDS if c.startswith("stud_")})
    obs["window_1_king_stud_left"] = ABSENT
    rec = reconcile(RULES, _claimed(obs), obs)
    assert "window_1_king_stud_left" not in rec.installed
