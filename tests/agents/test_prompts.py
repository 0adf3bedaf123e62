"""The Appendix A prompts are filled from the design's own ids, colours, types and files."""

from __future__ import annotations

import re

import pytest

from appliance.agents.prompting import COLOR_NAMES, filter_prompt, match_prompt, type_label
from appliance.agents.prompts import load_template
from appliance.design.model import TYPE_COLORS
from tests.agents.helpers import inputs, small_design
from tests.fixtures.reference_frame import provisional_design

LEFTOVER = re.compile(r"\$\{?[A-Za-z_]")


@pytest.mark.parametrize("design", [small_design(), provisional_design()],
                         ids=["small", "reference"])
@pytest.mark.parametrize("vision", [True, False])
def test_match_prompt_names_every_component_id_and_colour_of_the_design(design, vision):
    text = match_prompt(inputs(design), vision=vision)
    for cid in design.ids():
        assert re.search(rf"\b{re.escape(cid)}\b", text), cid
    for ctype in {c.type for c in design.components}:
        r, g, b = TYPE_COLORS[ctype]
        line = f"- {type_label(ctype)} is {COLOR_NAMES[(r, g, b)]} ({r},{g},{b})."
        assert line in text
    assert f'File: "{design.frame_id}_{len(design.components)} components.png"' in text
    assert f'File: "{design.frame_id}_Components.json"' in text
    assert not LEFTOVER.search(text), LEFTOVER.search(text).group(0)


def test_match_prompt_lists_only_the_colours_of_types_the_design_has():
    text = match_prompt(inputs(small_design()), vision=True)
    assert "Header is Red" not in text and "Diagonal Brace" not in text.split("2. ONTOLOGY")[0]
    assert "Stud is Cyan (0,255,255)." in text
    assert "stud_1 is leftmost and stud_2 is rightmost" in text
    assert "top_plate_layer_1, top_plate_layer_2" in text  # the design's own layer pair


def test_match_prompt_keeps_the_papers_reasoning_steps_and_output_format():
    text = match_prompt(inputs(provisional_design()), vision=True)
    for heading in ("3.1 Preprocessing", "3.2.1 Horizontals (bottom to top)",
                    "3.2.2 Verticals (conditional on opening)", "3.2.3 Diagonals",
                    "3.4 Dependency-Based Installation Inference", "3.5 Self-Verification",
                    '"filtered_rectangles": ["P4"]'):
        assert heading in text
    assert '"component_id": "stud_1"' in text and '"design_rectangle_id": "rect_003"' in text


@pytest.mark.parametrize("vision", [True, False])
def test_filter_prompt_has_no_placeholders_and_names_the_frames_rectangles(vision):
    inp = inputs(provisional_design(), installed=["bottom_plate", "stud_1", "stud_2"])
    text = filter_prompt(inp, vision=vision)
    assert not LEFTOVER.search(text)
    assert "(P0 through P2)" in text
    assert '"Perception_T021_3 rectangles.png" corresponds to "021_Color.png"' in text
    assert '"filtered_rectangles": ["P0", "P2"]' in text


def test_unknown_template_name_is_refused():
    with pytest.raises(ValueError, match="no prompt template"):
        load_template("planner")
