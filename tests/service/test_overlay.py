"""A confirmation outranks perception until perception contradicts it consistently."""

from __future__ import annotations

from appliance.service.overlay import ConfirmationOverlay
from appliance.state.store import Confirmation


def _conf(cid: str, action: str = "installed", i: int = 1) -> Confirmation:
    return Confirmation(i, f"req-{i:06d}", cid, action, "pin", 0.0)


def test_confirmed_install_counts_although_perception_misses_it():
    overlay = ConfirmationOverlay(contradict_cycles=3)
    overlay.add(_conf("stud_1"))
    result = overlay.apply({"bottom_plate"})
    assert result.installed == {"bottom_plate", "stud_1"}
    assert [c.component_id for c in result.applied] == ["stud_1"]


def test_perception_wins_after_consistent_contradiction():
    overlay = ConfirmationOverlay(contradict_cycles=3)
    overlay.add(_conf("stud_1"))
    for _ in range(2):
        assert "stud_1" in overlay.apply(set()).installed
    result = overlay.apply(set())
    assert "stud_1" not in result.installed
    assert [c.component_id for c in result.contradicted] == ["stud_1"]


def test_agreement_resets_the_contradiction_count():
    overlay = ConfirmationOverlay(contradict_cycles=2)
    overlay.add(_conf("stud_1"))
    overlay.apply(set())
    overlay.apply({"stud_1"})
    assert not overlay.apply(set()).contradicted


def test_cycles_without_observation_do_not_count_as_contradiction():
    overlay = ConfirmationOverlay(contradict_cycles=2)
    overlay.add(_conf("stud_1", "removed"))
    for _ in range(5):
        result = overlay.apply({"stud_1"}, observed=False)
    assert "stud_1" not in result.installed and not result.contradicted
