"""Eq. 1: the incremental frontier equals the frontier computed from scratch."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from appliance.planning.frontier import (
    Frontier,
    critical_path_lengths,
    frontier_from_scratch,
    prerequisites_of,
)
from tests.fixtures.reference_frame import provisional_design


def test_reference_frame_starts_with_only_the_bottom_plate_admissible() -> None:
    frontier = Frontier.from_design(provisional_design())
    assert frontier.snapshot() == {"bottom_plate"}


def test_installing_the_bottom_plate_admits_every_vertical_member_on_it() -> None:
    frontier = Frontier.from_design(provisional_design())
    delta = frontier.update({"bottom_plate"})
    assert "bottom_plate" in delta.removed
    assert {"stud_1", "window_1_king_stud_left", "window_1_cripple_down_1"} <= delta.added
    assert "window_1_trimmer_left_1" not in frontier.snapshot()


def test_removing_a_stud_withdraws_the_top_plate_from_the_frontier() -> None:
    design = provisional_design()
    frontier = Frontier.from_design(design)
    everything_but_top = {c for c in design.ids() if not c.startswith(("top_plate", "diagonal"))}
    frontier.update(everything_but_top)
    assert "top_plate_layer_1" in frontier.snapshot()
    delta = frontier.update(everything_but_top - {"stud_3"})
    assert delta.removed == {"top_plate_layer_1"}
    assert delta.added == {"stud_3"}


def test_critical_path_of_reference_frame_is_nine_tasks_long() -> None:
    lengths = critical_path_lengths(prerequisites_of(provisional_design()))
    assert lengths["bottom_plate"] == 9
    assert lengths["top_plate_layer_2"] == 1


@st.composite
def dags_and_histories(draw):  # type: ignore[no-untyped-def]
    n = draw(st.integers(1, 9))
    prereq = {
        f"c{i}": [f"c{j}" for j in draw(st.sets(st.integers(0, max(i - 1, 0)), max_size=3)) if j < i]
        for i in range(n)
    }
    steps = draw(st.lists(st.sets(st.sampled_from(sorted(prereq))), min_size=1, max_size=8))
    return prereq, steps


@settings(max_examples=150, deadline=None)
@given(dags_and_histories())
def test_incremental_frontier_matches_eq1_after_any_sequence_of_changes(case) -> None:  # type: ignore[no-untyped-def]
    prereq, steps = case
    frontier = Frontier(prereq)
    for installed in steps:
        before = frontier.snapshot()
        delta = frontier.update(installed)
        expected = frontier_from_scratch(prereq, installed)
        assert frontier.snapshot() == expected
        assert delta.added == expected - before and delta.removed == before - expected
