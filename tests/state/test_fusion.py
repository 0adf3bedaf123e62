"""Temporal fusion: hysteresis, and occlusion keeps the last known state."""

from __future__ import annotations

from appliance.perception.model import ComponentEvidence
from appliance.state.fusion import TemporalFusion
from appliance.state.model import ComponentState, StateResult
from appliance.state.settings import FusionSettings

IDS = ["bottom_plate", "stud_1"]


def _frame(installed: set[str], unclear: set[str] = frozenset()) -> StateResult:
    comps = []
    for cid in IDS:
        on = cid in installed
        status = "matched_with_high_confidence" if on else ("unclear" if cid in unclear else "not_matched")
        comps.append(ComponentState(component_id=cid, type="stud", bounding_box=[0, 0, 1, 1],
                                    status="installed" if on else "uninstalled", match_status=status))
    return StateResult(design="d", installed=sorted(installed), uninstalled=sorted(set(IDS) - installed),
                       components=comps)


def _occluded(cid: str) -> list[ComponentEvidence]:
    return [ComponentEvidence(component_id=cid, pixels=100, occluded=0.9)]


def test_member_counts_installed_only_after_consistent_frames():
    fusion = TemporalFusion(FusionSettings(frames_to_install=3, frames_to_remove=2))
    assert fusion.update(_frame(set())).installed == []
    assert fusion.update(_frame({"stud_1"})).installed == []
    assert fusion.update(_frame({"stud_1"})).installed == []
    assert fusion.update(_frame({"stud_1"})).installed == ["stud_1"]


def test_single_flicker_does_not_change_the_state():
    fusion = TemporalFusion(FusionSettings(frames_to_install=2, frames_to_remove=2))
    fusion.update(_frame({"bottom_plate"}))
    out = fusion.update(_frame(set()))  # one frame misses it
    assert out.installed == ["bottom_plate"]
    assert fusion.update(_frame({"bottom_plate"})).installed == ["bottom_plate"]
    out = fusion.update(_frame(set()))
    assert out.installed == ["bottom_plate"]  # the run was broken by the good frame
    assert fusion.update(_frame(set())).installed == []


def test_occlusion_by_a_person_keeps_the_last_known_state():
    fusion = TemporalFusion(FusionSettings(frames_to_install=1, frames_to_remove=1))
    fusion.update(_frame({"bottom_plate", "stud_1"}))
    for _ in range(5):
        out = fusion.update(_frame({"bottom_plate"}), evidence=_occluded("stud_1"))
        assert "stud_1" in out.installed
        stud = next(c for c in out.components if c.component_id == "stud_1")
        assert stud.status == "installed" and stud.reason.startswith("held since frame 0")
    assert "stud_1" not in fusion.update(_frame({"bottom_plate"})).installed


def test_unclear_member_keeps_its_state_without_evidence():
    fusion = TemporalFusion(FusionSettings(frames_to_install=1, frames_to_remove=1))
    fusion.update(_frame({"stud_1"}))
    out = fusion.update(_frame(set(), unclear={"stud_1"}))
    assert out.installed == ["stud_1"]
    assert fusion.installed() == {"stud_1"}


def _hidden_frame(installed: set[str], hidden: str) -> StateResult:
    """A frame that reports ``hidden`` occluded (in neither list)."""
    out = _frame(installed - {hidden})
    comps = [c.model_copy(update={"status": "occluded", "match_status": "unclear"})
             if c.component_id == hidden else c for c in out.components]
    return out.model_copy(update={"components": comps,
                                  "uninstalled": [c for c in out.uninstalled if c != hidden]})


def test_an_occluded_member_stays_occluded_with_its_last_known_state():
    fusion = TemporalFusion(FusionSettings(frames_to_install=1, frames_to_remove=1))
    fusion.update(_frame({"bottom_plate", "stud_1"}))
    for _ in range(4):
        out = fusion.update(_hidden_frame({"bottom_plate"}, "stud_1"))
        stud = next(c for c in out.components if c.component_id == "stud_1")
        assert stud.status == "occluded" and stud.last_known == "installed"
        assert "stud_1" not in out.installed and "stud_1" not in out.uninstalled
        assert out.known_installed() == ["bottom_plate", "stud_1"]
    assert fusion.installed() == {"bottom_plate", "stud_1"}
    out = fusion.update(_frame({"bottom_plate"}))  # seen again, gone: one frame removes it
    assert "stud_1" in out.uninstalled


def test_a_member_occluded_from_the_first_frame_has_no_last_known_state():
    fusion = TemporalFusion()
    out = fusion.update(_hidden_frame({"bottom_plate"}, "stud_1"))
    stud = next(c for c in out.components if c.component_id == "stud_1")
    assert stud.status == "occluded" and getattr(stud, "last_known", None) is None
    assert out.known_installed() == ["bottom_plate"]
