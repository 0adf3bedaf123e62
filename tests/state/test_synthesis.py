"""synthesize: Filter agent, Match agent and Gamma_rules together."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.agents.base import AgentChain
from appliance.agents.geometric import GeometricBackend
from appliance.camera.frame import read_frame_dir
from appliance.design.model import load_design
from appliance.state.synthesis import synthesize
from tests.fixtures.reference_frame import provisional_design
from tests.state.synthetic import box, scene_frame, synthetic_perception, with_openings

DESIGN = with_openings(provisional_design())


def _chain() -> AgentChain:
    return AgentChain([GeometricBackend()])


def _valid_state(rng: np.random.Generator) -> set[str]:
    """A random prerequisite-closed installed set (an assembly order stopped anywhere)."""
    by = DESIGN.by_id()
    done: list[str] = []
    while len(done) < len(by):
        ready = [c for c in by if c not in done and set(by[c].prerequisites) <= set(done)]
        done.append(ready[int(rng.integers(len(ready)))])
    return set(done[: int(rng.integers(0, len(done) + 1))])


@pytest.mark.parametrize("use_filter", [True, False])
def test_random_assembly_states_are_recovered_exactly(use_filter):
    rng = np.random.default_rng(42)
    for _ in range(25):
        installed = _valid_state(rng)
        p = synthetic_perception(DESIGN, installed, rng, drop=0.25,
                                 spurious=[box(250, 10, 262, 11.5), box(126, 40, 130, 44)])
        state = synthesize(DESIGN, scene_frame(DESIGN, installed), p, _chain(),
                           use_filter=use_filter)
        assert set(state.installed) == installed
        assert len(state.components) == len(DESIGN.components)
        assert set(state.installed) | set(state.uninstalled) == set(DESIGN.ids())


def test_person_over_a_stud_under_an_installed_top_plate_reports_it_occluded_not_inferred():
    installed = set(DESIGN.ids())
    p = synthetic_perception(DESIGN, installed, np.random.default_rng(3),
                             occluded={"stud_3": 1.0})
    state = synthesize(DESIGN, None, p, _chain())
    stud = next(c for c in state.components if c.component_id == "stud_3")
    assert stud.status == "occluded" and stud.inference_type is None, stud
    assert "stud_3" not in state.installed and "stud_3" not in state.uninstalled
    assert state.occluded() == ["stud_3"]
    assert any(a.component_id == "stud_3" and a.code == "ADD_SUPPORT" for a in state.audit)


def test_a_mostly_hidden_member_with_a_rectangle_of_its_own_stays_installed():
    installed = set(DESIGN.ids())
    p = synthetic_perception(DESIGN, installed, np.random.default_rng(3),
                             occluded={"stud_3": 0.7})
    state = synthesize(DESIGN, None, p, _chain())
    stud = next(c for c in state.components if c.component_id == "stud_3")
    assert stud.status == "installed" and stud.matched_to is not None, stud


def test_hidden_lower_header_layer_is_multi_layer_inference():
    installed = set(DESIGN.ids())
    p = synthetic_perception(DESIGN, installed, np.random.default_rng(4))
    state = synthesize(DESIGN, None, p, _chain())
    layer = next(c for c in state.components if c.component_id == "window_1_header_layer_1")
    assert layer.status == "installed" and layer.inference_type == "multi_layer_inference"


def test_occluded_member_without_dependents_is_reported_occluded_not_uninstalled():
    installed = {"bottom_plate", "stud_1", "stud_2"}
    p = synthetic_perception(DESIGN, installed | {"stud_3"}, np.random.default_rng(5),
                             occluded={"stud_3": 1.0})
    state = synthesize(DESIGN, None, p, _chain())
    stud = next(c for c in state.components if c.component_id == "stud_3")
    assert stud.status == "occluded" and stud.match_status == "unclear"


def test_base_mode_ignores_the_design_aligned_rectangles():
    installed = set(DESIGN.ids())
    p = synthetic_perception(DESIGN, installed, np.random.default_rng(6))
    frame = scene_frame(DESIGN, installed)  # grey colour: nothing looks like lumber
    state = synthesize(DESIGN, frame, p, _chain(), mode="base")
    assert state.installed == []
    assert state.mode == "base"


def test_rendered_frames_are_recovered_exactly(rendered):
    from appliance.perception.pipeline import perceive

    design_path, data, truth = rendered
    design = load_design(design_path)
    for name, installed in truth.items():
        frame = read_frame_dir(data / name)
        state = synthesize(design, frame, perceive(frame, design), _chain())
        assert set(state.installed) == installed, name
