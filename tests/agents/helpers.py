"""Small designs, rectangles and agent inputs built in code for the agent tests."""

from __future__ import annotations

import numpy as np

from appliance.agents.base import AgentInputs
from appliance.camera.frame import CameraInfo, Frame
from appliance.design.model import Design, parse_design
from appliance.design.scm import box_geometry
from appliance.perception.model import Perception, Rectangle


def _comp(cid: str, ctype: str, box: tuple[float, float, float, float],
          prereq: list[str], group: str | None = None, index: int = 1) -> dict:
    x0, y0, x1, y1 = box
    return {
        "component_id": cid, "type": ctype, "dxf_entity_id": [f"H{len(cid)}{cid[-1]}"],
        "geometry": box_geometry(x0, y0, x1, y1,
                                 orientation_deg=0.0 if x1 - x0 >= y1 - y0 else 90.0),
        "layer": {"group_id": group, "index": index},
        "topology": {"connected_to": [], "prerequisites": prereq},
        "physical": {"mass_kg": 5.0, "material": "SPF"},
    }


def small_design() -> Design:
    """A five-member wall: bottom plate, two studs, a two-layer top plate."""
    comps = [
        _comp("bottom_plate", "bottom_plate", (0, 0, 48, 1.5), []),
        _comp("stud_1", "stud", (0, 1.5, 1.5, 94.125), ["bottom_plate"]),
        _comp("stud_2", "stud", (46.5, 1.5, 48, 94.125), ["bottom_plate"]),
        _comp("top_plate_layer_1", "top_plate", (0, 94.125, 48, 95.625),
              ["stud_1", "stud_2"], "top_plate", 1),
        _comp("top_plate_layer_2", "top_plate", (0, 95.625, 48, 97.125),
              ["top_plate_layer_1"], "top_plate", 2),
    ]
    return parse_design({"frame_id": "Test Wall - Frame 7", "wall_name": "Test Wall",
                         "components": comps}, "<small design>")


def tiny_design() -> Design:
    """Three members (bottom plate, two studs): the smallest prompt for the real-model test."""
    data = small_design().model_dump(mode="json")
    data["components"] = data["components"][:3]
    return parse_design(data, "<tiny design>")


def rectangles_for(design: Design, installed: list[str],
                   extra: list[tuple[float, float, float, float]] = ()) -> Perception:
    """Perception whose rectangles sit exactly on the installed members (plus extra boxes)."""
    by_id = design.by_id()
    boxes = [tuple(by_id[c].geometry.bounding_box) for c in installed] + list(extra)
    rects = []
    for i, (x0, y0, x1, y1) in enumerate(boxes):
        w, h = x1 - x0, y1 - y0
        rects.append(Rectangle(id=f"P{i}", corners=[[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
                               center=[(x0 + x1) / 2, (y0 + y1) / 2], size=[max(w, h), min(w, h)],
                               orientation_deg=0.0 if w >= h else 90.0, height_in=5.5,
                               depth_coverage=0.9))
    return Perception(design=design.frame_id, profile="indoor", rectangles=rects)


def frame(truth: list[str] | None = None, size: tuple[int, int] = (96, 160)) -> Frame:
    """A small RGB-D frame (grey colour, flat depth), with truth when given."""
    h, w = size
    return Frame(color=np.full((h, w, 3), 120, np.uint8), depth=np.full((h, w), 3800, np.uint16),
                 camera=CameraInfo(width=w, height=h, cx=w / 2, cy=h / 2), index=21,
                 truth={"installed": truth} if truth is not None else None)


def inputs(design: Design | None = None, installed: list[str] | None = None,
           images: bool = True, **kw: object) -> AgentInputs:
    """Agent inputs for a design with the given members installed (rectangles on them)."""
    design = design or small_design()
    installed = design.ids() if installed is None else installed
    extra = kw.pop("extra", [])
    img = np.zeros((60, 80, 3), np.uint8)
    return AgentInputs(design=design, perception=rectangles_for(design, installed, extra),
                       frame=kw.pop("frame", frame(installed)),  # type: ignore[arg-type]
                       design_image=img + 1 if images else None,
                       perception_image=img + 2 if images else None, **kw)  # type: ignore[arg-type]
