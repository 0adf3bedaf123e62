"""/design.png and /state.png: the design image coloured by what is installed, planned, confirmed."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from appliance.design.model import TYPE_COLORS, Design

GREY = (205, 205, 205)
DARK = (60, 60, 60)
FRONTIER = (255, 214, 102)  # light amber: may be installed next


class Canvas:
    """Design inches -> image pixels (design y up = image rows up), like design/image.py."""

    def __init__(self, design: Design, px_per_inch: float = 3.0, margin_px: int = 30) -> None:
        x0, y0, x1, y1 = design.extent()
        self.scale, self.margin = px_per_inch, margin_px
        self.x0, self.y1 = x0, y1
        self.width = int(round((x1 - x0) * px_per_inch)) + 2 * margin_px
        self.height = int(round((y1 - y0) * px_per_inch)) + 2 * margin_px

    def to_px(self, points: np.ndarray) -> np.ndarray:
        """Design inches (N, 2) -> pixel coordinates (N, 2)."""
        pts = np.asarray(points, dtype=float)
        u = (pts[:, 0] - self.x0) * self.scale + self.margin
        v = (self.y1 - pts[:, 1]) * self.scale + self.margin
        return np.stack([u, v], axis=1)


def _draw_order(design: Design) -> list[Any]:
    """Lower layers first so that what the camera sees from above is drawn on top."""
    return sorted(design.components, key=lambda c: (c.geometry.z_range[1], c.type == "diagonal_brace"))


def render_state(design: Design, installed: set[str] | None = None,
                 frontier: set[str] | None = None, assigned: dict[str, str] | None = None,
                 confirmed: dict[str, str] | None = None) -> np.ndarray:
    """RGB image: installed members in their type colour, the frontier amber, the rest grey.

    With `installed=None` every member is drawn in its type colour (the design image).
    """
    canvas = Canvas(design)
    img = np.full((canvas.height, canvas.width, 3), 255, np.uint8)
    frontier, assigned, confirmed = frontier or set(), assigned or {}, confirmed or {}
    for comp in _draw_order(design):
        cid = comp.component_id
        pts = canvas.to_px(np.asarray(comp.geometry.corners)).round().astype(np.int32)
        on = installed is None or cid in installed
        fill = TYPE_COLORS.get(comp.type, (128, 128, 128)) if on else (
            FRONTIER if cid in frontier else GREY)
        cv2.fillPoly(img, [pts], fill, lineType=cv2.LINE_AA)
        cv2.polylines(img, [pts], True, DARK, 2 if cid in frontier else 1, lineType=cv2.LINE_AA)
        if cid in assigned or cid in confirmed:
            cx, cy = pts.mean(axis=0).astype(int)
            label = assigned.get(cid, "")
            if cid in confirmed:
                label = (label + " ok") if confirmed[cid] == "installed" else (label + " x")
            cv2.putText(img, label.strip(), (int(cx) - 12, int(cy)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def png_bytes(rgb: np.ndarray) -> bytes:
    """Encode an RGB image as PNG."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    if not ok:
        raise ValueError("PNG encoding failed")
    return bytes(buf)
