"""Chat messages for the Match and Filter agents, built from the Appendix A templates.

Two forms: *vision* (the design image, the perception image or raw RGB frame, and the scene
photo attached as base64 PNG data URLs) and *text* (the SCM and the rectangles as compact JSON
in the user message, for text-only models). Both carry the same JSON blocks, marked with
``### <NAME> JSON`` header lines, so a scripted server can read back what it was asked.
"""

from __future__ import annotations

import base64
import json
import re
from typing import Any

import numpy as np

from appliance.agents.base import AgentInputs, BackendUnavailableError
from appliance.agents.prompts import load_template
from appliance.agents.schemas import InferenceType, MatchStatus
from appliance.design.model import TYPE_COLORS, Design

COLOR_NAMES: dict[tuple[int, int, int], str] = {
    (0, 255, 255): "Cyan",
    (255, 165, 0): "Orange",
    (255, 255, 0): "Yellow",
    (255, 0, 0): "Red",
    (0, 0, 255): "Blue",
    (0, 255, 0): "Lime",
    (255, 0, 255): "Magenta",
    (138, 43, 226): "Violet",
    (0, 128, 0): "Green",
    (139, 69, 19): "Brown",
}
MATCH_STATUSES: tuple[str, ...] = MatchStatus.__args__  # type: ignore[attr-defined]
INFERENCE_TYPES: tuple[str, ...] = InferenceType.__args__  # type: ignore[attr-defined]
REASON_MAX = 160  # schema limit sent to models (the pydantic model allows more)
MAX_IMAGE_SIDE = 1280
_BLOCK = re.compile(r"^### ([A-Z][A-Z ]*) JSON\n(.+)$", re.MULTILINE)


def type_label(ctype: str) -> str:
    """`king_stud` -> `King Stud`."""
    return " ".join(w.capitalize() for w in ctype.split("_"))


def design_rectangle_id(index: int) -> str:
    """The design image label of the component at `index` in the SCM (rect_000, rect_001...)."""
    return f"rect_{index:03d}"


def file_names(inputs: AgentInputs) -> dict[str, str]:
    """File names the prompts refer to, in the paper's pattern, from this design and frame."""
    design, n_rect = inputs.design, len(inputs.perception.rectangles)
    tag = f"T{inputs.frame.index:03d}" if inputs.frame is not None else "T000"
    return {
        "design_image_name": f"{design.frame_id}_{len(design.components)} components.png",
        "scm_name": f"{design.frame_id}_Components.json",
        "perception_image_name": f"Perception_{tag}_{n_rect} rectangles.png",
        "scene_image_name": f"{tag[1:]}_Color.png",
    }


def _types_in(design: Design) -> list[str]:
    present = {c.type for c in design.components}
    return [t for t in TYPE_COLORS if t in present]


def _naming_examples(design: Design) -> dict[str, str]:
    comps = design.components
    studs = sorted((c for c in comps if c.type == "stud"), key=lambda c: c.geometry.center[0])
    if not studs:  # a frame without common studs: any vertical-ish members
        studs = sorted(comps, key=lambda c: c.geometry.center[0])
    layered: dict[str, list[str]] = {}
    for c in comps:
        if c.layer.group_id:
            layered.setdefault(c.layer.group_id, []).append(c.component_id)
    pairs = [ids for ids in layered.values() if len(ids) > 1]
    inner = next(
        (c.component_id for c in comps if c.layer.group_id and c.layer.index > 1
         and c.type in ("trimmer", "king_stud", "cripple", "stud")),
        next((c.component_id for c in comps if c.layer.index > 1), comps[-1].component_id),
    )
    order = (f"{studs[0].component_id} must be left of {studs[1].component_id}"
             if len(studs) > 1 else f"{studs[0].component_id} must lie inside the frame")
    return {
        "leftmost_stud": studs[0].component_id,
        "rightmost_stud": studs[-1].component_id,
        "inner_layer_example": inner,
        "layer_pair_example": ", ".join(pairs[0][:2]) if pairs else "two layers of one header",
        "order_example": order,
    }


def _input_form(vision: bool, mode: str) -> str:
    if vision:
        second = "the raw scene photo (RGB)" if mode == "base" else "the perception image"
        return (f"The images are attached to the user message in this order: the design image, "
                f"{second}. The metadata JSON is given as text in the user message.")
    return ("The images are not attached in this conversation. The metadata JSON and the "
            "perception rectangles (id, centre, [length, width], long-axis orientation in "
            "degrees, height above the table) are given as JSON text in the user message, in "
            "the same design frame: inches, x to the right, y up.")


def match_prompt(inputs: AgentInputs, vision: bool) -> str:
    """The Match agent's system prompt (Appendix A.A) filled from this design and frame."""
    design = inputs.design
    first = design.components[0]
    example = next((i for i, c in enumerate(design.components) if c.type == "stud"), 0)
    colors = [f"- {type_label(t)} is {COLOR_NAMES.get(TYPE_COLORS[t], 'RGB')} "
              f"({','.join(str(v) for v in TYPE_COLORS[t])})." for t in _types_in(design)]
    values = {
        **file_names(inputs),
        **_naming_examples(design),
        "input_form": _input_form(vision, inputs.mode),
        "label_example": (f"label 0 is design rectangle {design_rectangle_id(0)} "
                          f"({first.component_id})"),
        "color_lines": "\n".join(colors),
        "last_rectangle_index": str(max(len(inputs.perception.rectangles) - 1, 0)),
        "frame_id": design.frame_id,
        "wall_name": design.wall_name,
        "component_count": str(len(design.components)),
        "type_names": ", ".join(type_label(t) for t in _types_in(design)),
        "component_ids": ", ".join(design.ids()),
        "example_id": design.components[example].component_id,
        "example_rect": design_rectangle_id(example),
        "example_reason": "Vertical span consistent; connects bottom plate",
    }
    return load_template("match").substitute(values)


def filter_prompt(inputs: AgentInputs, vision: bool) -> str:
    """The Filter agent's system prompt (Appendix A.B) filled from this design and frame."""
    design, rects = inputs.design, inputs.perception.rectangles
    ids = [r.id for r in rects] or ["P0"]
    values = {
        **file_names(inputs),
        "input_form": "" if vision else _input_form(False, inputs.mode),
        "last_rectangle_index": str(max(len(rects) - 1, 0)),
        "frame_id": design.frame_id,
        "type_names": ", ".join(type_label(t) for t in _types_in(design)),
        "component_count": str(len(design.components)),
        "example_first": ids[0],
        "example_second": ids[min(5, len(ids) - 1)],
    }
    return load_template("filter").substitute(values)


def _r(v: float) -> float:
    return round(float(v), 2)


def scm_payload(design: Design) -> dict[str, Any]:
    """The SCM in the compact form sent to models (what matching needs, rounded)."""
    comps = []
    for i, c in enumerate(design.components):
        g = c.geometry
        comps.append({
            "component_id": c.component_id,
            "type": c.type,
            "design_rectangle_id": design_rectangle_id(i),
            "dxf_entity_id": c.dxf_entity_id,
            "bounding_box": [_r(v) for v in g.bounding_box],
            "z_range": [_r(v) for v in g.z_range],
            "length": _r(g.length),
            "width": _r(g.width),
            "orientation_deg": _r(g.orientation_deg),
            "layer_group": c.layer.group_id,
            "connected_to": c.topology.connected_to,
            "prerequisites": c.topology.prerequisites,
        })
    return {"frame_id": design.frame_id, "wall_name": design.wall_name,
            "construction_constants": design.construction_constants, "components": comps}


def rectangles_payload(inputs: AgentInputs) -> list[dict[str, Any]]:
    """The perception rectangles in the compact form sent to models (design inches)."""
    out = []
    for r in inputs.perception.rectangles:
        item: dict[str, Any] = {"id": r.id, "center": [_r(v) for v in r.center],
                                "size": [_r(v) for v in r.size],
                                "orientation_deg": _r(r.orientation_deg)}
        if r.height_in is not None:
            item["height_in"] = _r(r.height_in)
        item["depth_coverage"] = _r(r.depth_coverage)
        out.append(item)
    return out


def _block(name: str, data: Any) -> str:
    return f"### {name} JSON\n{json.dumps(data, separators=(',', ':'))}"


def extract_blocks(text: str) -> dict[str, Any]:
    """The `### NAME JSON` blocks of a user message, parsed (inverse of the builders)."""
    out: dict[str, Any] = {}
    for match in _BLOCK.finditer(text):
        try:
            out[match.group(1)] = json.loads(match.group(2))
        except json.JSONDecodeError:
            continue
    return out


def png_data_url(image: np.ndarray, max_side: int = MAX_IMAGE_SIDE) -> str:
    """An RGB image as a `data:image/png;base64,...` URL, downscaled to `max_side` pixels."""
    import cv2

    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an RGB image, got shape {image.shape}")
    h, w = image.shape[:2]
    scale = max_side / max(h, w)
    if scale < 1:
        image = cv2.resize(image, (round(w * scale), round(h * scale)),
                           interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]))
    if not ok:
        raise ValueError("PNG encoding failed")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def _image_part(image: np.ndarray) -> dict[str, Any]:
    return {"type": "image_url", "image_url": {"url": png_data_url(image)}}


def _design_image(inputs: AgentInputs) -> np.ndarray:
    if inputs.design_image is not None:
        return inputs.design_image
    try:
        from appliance.design.image import render_design_image
    except ImportError as exc:
        raise BackendUnavailableError(f"no design image and no renderer: {exc}") from None
    return render_design_image(inputs.design)


def _perception_image(inputs: AgentInputs) -> np.ndarray:
    if inputs.perception_image is not None:
        return inputs.perception_image
    try:
        from appliance.perception.image import render_perception_image
    except ImportError as exc:
        raise BackendUnavailableError(f"no perception image and no renderer: {exc}") from None
    return render_perception_image(inputs.design, inputs.perception)


def _scene_photo(inputs: AgentInputs) -> np.ndarray:
    if inputs.frame is None:
        raise BackendUnavailableError("the vision prompts need the RGB frame")
    return inputs.frame.color


def match_messages(inputs: AgentInputs, vision: bool) -> list[dict[str, Any]]:
    """OpenAI-style chat messages for the Match agent."""
    names = file_names(inputs)
    blocks = [_block("SCM", scm_payload(inputs.design))]
    if inputs.mode == "base":
        if not vision:
            raise BackendUnavailableError("the Base input (raw RGB) needs a vision model")
        text = "\n".join([f"Metadata JSON ({names['scm_name']}):", *blocks,
                          "Attached: the design image and the raw scene photo."])
        content: Any = [{"type": "text", "text": text}, _image_part(_design_image(inputs)),
                        _image_part(_scene_photo(inputs))]
    else:
        blocks.append(_block("RECTANGLES", rectangles_payload(inputs)))
        text = "\n".join([f"Metadata JSON ({names['scm_name']}) and perception rectangles "
                          f"({names['perception_image_name']}):", *blocks])
        if vision:
            content = [{"type": "text", "text": text}, _image_part(_design_image(inputs)),
                       _image_part(_perception_image(inputs))]
        else:
            content = text
    return [{"role": "system", "content": match_prompt(inputs, vision)},
            {"role": "user", "content": content}]


def filter_messages(inputs: AgentInputs, vision: bool) -> list[dict[str, Any]]:
    """OpenAI-style chat messages for the Filter agent."""
    x0, y0, x1, y1 = inputs.design.extent()
    blocks = [_block("FRAME", {"frame_id": inputs.design.frame_id,
                               "extent_in": [_r(x0), _r(y0), _r(x1), _r(y1)]}),
              _block("RECTANGLES", rectangles_payload(inputs))]
    text = "\n".join(["Perception rectangles (design inches):", *blocks])
    content: Any = text
    if vision:
        content = [{"type": "text", "text": text}, _image_part(_perception_image(inputs)),
                   _image_part(_scene_photo(inputs))]
    return [{"role": "system", "content": filter_prompt(inputs, vision)},
            {"role": "user", "content": content}]


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, {"type": "null"}]}


def match_schema(inputs: AgentInputs) -> dict[str, Any]:
    """JSON schema of a Match reply narrowed to this frame's component and rectangle ids."""
    ids = inputs.design.ids()
    rect_ids = [r.id for r in inputs.perception.rectangles]
    rect = {"type": "string", "enum": rect_ids} if rect_ids else None
    item = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "component_id": {"type": "string", "enum": ids},
            "match_status": {"type": "string", "enum": list(MATCH_STATUSES)},
            "matched_to": _nullable(rect) if rect else {"type": "null"},
            "design_rectangle_id": _nullable({"type": "string", "enum": [
                design_rectangle_id(i) for i in range(len(ids))]}),
            "inference_type": _nullable({"type": "string", "enum": list(INFERENCE_TYPES)}),
            "reason": {"type": "string", "maxLength": REASON_MAX},
        },
        "required": ["component_id", "match_status", "matched_to", "design_rectangle_id",
                     "inference_type", "reason"],
    }
    filtered: dict[str, Any] = {"type": "array", "items": rect, "maxItems": len(rect_ids)} \
        if rect else {"type": "array", "maxItems": 0}
    return {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "filtered_rectangles": filtered,
            "component_matches": {"type": "array", "items": item,
                                  "minItems": len(ids), "maxItems": len(ids)},
        },
        "required": ["filtered_rectangles", "component_matches"],
    }


def filter_schema(inputs: AgentInputs) -> dict[str, Any]:
    """JSON schema of a Filter reply narrowed to this frame's rectangle ids."""
    rect_ids = [r.id for r in inputs.perception.rectangles]
    items: dict[str, Any] = ({"type": "array", "items": {"type": "string", "enum": rect_ids},
                              "maxItems": len(rect_ids)} if rect_ids
                             else {"type": "array", "maxItems": 0})
    return {"type": "object", "additionalProperties": False,
            "properties": {"filtered_rectangles": items}, "required": ["filtered_rectangles"]}
