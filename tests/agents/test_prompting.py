"""Message builders: text form for text-only models, vision form with PNG data URLs."""

from __future__ import annotations

import base64

import cv2
import numpy as np
import pytest

from appliance.agents.base import AgentInputs, BackendUnavailableError, validate_match
from appliance.agents.prompting import (
    extract_blocks,
    filter_messages,
    filter_schema,
    match_messages,
    match_schema,
    png_data_url,
)
from appliance.agents.scripted import overlap_match
from tests.agents.helpers import inputs


def _decode(url: str) -> np.ndarray:
    assert url.startswith("data:image/png;base64,")
    raw = base64.b64decode(url.split(",", 1)[1])
    return cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]


def test_text_match_messages_carry_the_scm_and_rectangles_as_json_blocks():
    inp = inputs(installed=["bottom_plate", "stud_2"])
    system, user = match_messages(inp, vision=False)
    assert system["role"] == "system" and "ROLE AND TASK OBJECTIVE" in system["content"]
    assert isinstance(user["content"], str)
    blocks = extract_blocks(user["content"])
    assert [c["component_id"] for c in blocks["SCM"]["components"]] == inp.design.ids()
    assert blocks["SCM"]["components"][2]["design_rectangle_id"] == "rect_002"
    assert [r["id"] for r in blocks["RECTANGLES"]] == ["P0", "P1"]
    assert blocks["RECTANGLES"][1]["center"] == [47.25, 47.81]


def test_vision_match_messages_attach_design_and_perception_images_as_png_data_urls():
    inp = inputs(images=True)
    user = match_messages(inp, vision=True)[1]["content"]
    assert [p["type"] for p in user] == ["text", "image_url", "image_url"]
    assert int(_decode(user[1]["image_url"]["url"])[0, 0, 0]) == 1  # the design image
    assert int(_decode(user[2]["image_url"]["url"])[0, 0, 0]) == 2  # the perception image


def test_base_mode_sends_the_raw_frame_instead_of_the_perception_image():
    inp = inputs(images=True)
    inp.mode = "base"
    user = match_messages(inp, vision=True)[1]["content"]
    assert "RECTANGLES" not in extract_blocks(user[0]["text"])
    assert _decode(user[2]["image_url"]["url"]).shape == inp.frame.color.shape
    with pytest.raises(BackendUnavailableError, match="vision"):
        match_messages(inp, vision=False)


def test_filter_vision_messages_send_perception_image_and_scene_photo():
    inp = inputs(images=True)
    user = filter_messages(inp, vision=True)[1]["content"]
    assert int(_decode(user[1]["image_url"]["url"])[0, 0, 0]) == 2
    assert int(_decode(user[2]["image_url"]["url"])[0, 0, 0]) == 120  # the scene photo
    blocks = extract_blocks(user[0]["text"])
    assert blocks["FRAME"]["extent_in"] == [0, 0, 48, 97.12]


def test_vision_without_frame_is_unavailable_not_a_crash():
    inp = inputs(images=True)
    inp = AgentInputs(design=inp.design, perception=inp.perception, frame=None,
                      design_image=inp.design_image, perception_image=inp.perception_image)
    with pytest.raises(BackendUnavailableError, match="RGB frame"):
        filter_messages(inp, vision=True)


def test_large_images_are_downscaled_before_encoding():
    big = np.zeros((1440, 2560, 3), np.uint8)
    assert _decode(png_data_url(big, max_side=640)).shape == (360, 640, 3)
    with pytest.raises(ValueError):
        png_data_url(np.zeros((10, 10), np.uint8))


def test_match_schema_is_narrowed_to_this_frames_ids():
    inp = inputs(installed=["bottom_plate", "stud_1"])
    schema = match_schema(inp)
    item = schema["properties"]["component_matches"]["items"]
    assert item["properties"]["component_id"]["enum"] == inp.design.ids()
    assert item["properties"]["matched_to"]["anyOf"][0]["enum"] == ["P0", "P1"]
    assert schema["properties"]["component_matches"]["minItems"] == 5
    assert filter_schema(inp)["properties"]["filtered_rectangles"]["items"]["enum"] == ["P0", "P1"]
    empty = inputs(installed=[])
    assert match_schema(empty)["properties"]["filtered_rectangles"]["maxItems"] == 0


def test_a_reply_shaped_by_the_schema_passes_the_chains_validation():
    inp = inputs(installed=["bottom_plate", "stud_1"])
    system, user = match_messages(inp, vision=False)
    blocks = extract_blocks(user["content"])
    reply = validate_match(overlap_match(blocks["SCM"], blocks["RECTANGLES"]), inp)
    status = {m.component_id: m.match_status for m in reply.component_matches}
    assert status["stud_1"] == "matched_with_high_confidence"
    assert status["stud_2"] == "not_matched"
