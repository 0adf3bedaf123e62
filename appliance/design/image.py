"""The design image I^des (Appendix A): fixed type colours, numeric and fractional labels,
red type annotations above studs and below king studs / trimmers.

`design_image_transform` is shared with the perception and state images so that all three
are drawn in the same pixel frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from appliance.design.model import TYPE_COLORS, Component, Design

FONT = cv2.FONT_HERSHEY_SIMPLEX
RED = (220, 0, 0)


@dataclass
class ImageTransform:
    """Design inches -> image pixels (x right, design y up = image rows up)."""

    px_per_inch: float
    margin_px: int
    x0: float
    y1: float
    width: int
    height: int

    def to_px(self, points_in: np.ndarray) -> np.ndarray:
        """(N, 2) design inches -> (N, 2) float pixel coordinates."""
        p = np.asarray(points_in, dtype=float).reshape(-1, 2)
        x = (p[:, 0] - self.x0) * self.px_per_inch + self.margin_px
        y = (self.y1 - p[:, 1]) * self.px_per_inch + self.margin_px
        return np.stack([x, y], axis=1)


def design_image_transform(design: Design, px_per_inch: float = 4.0,
                           margin_px: int = 40) -> ImageTransform:
    """The pixel frame of the design image: the frame's extent plus a margin."""
    x0, y0, x1, y1 = design.extent()
    width = int(np.ceil((x1 - x0) * px_per_inch)) + 2 * margin_px
    height = int(np.ceil((y1 - y0) * px_per_inch)) + 2 * margin_px
    return ImageTransform(px_per_inch, margin_px, x0, y1, width, height)


def _label(c: Component, index: int) -> str:
    extra = c.model_extra or {}
    return str(extra.get("label", index))


def _text(img: np.ndarray, text: str, center: tuple[float, float], color, scale: float) -> None:
    (w, h), _ = cv2.getTextSize(text, FONT, scale, 1)
    org = (int(round(center[0] - w / 2)), int(round(center[1] + h / 2)))
    cv2.putText(img, text, org, FONT, scale, (255, 255, 255), 3, cv2.LINE_AA)
    cv2.putText(img, text, org, FONT, scale, color, 1, cv2.LINE_AA)


def _box(text: str, center: tuple[float, float], scale: float) -> tuple[float, float, float, float]:
    (w, h), _ = cv2.getTextSize(text, FONT, scale, 1)
    return (center[0] - w / 2 - 1, center[1] - h / 2 - 1, center[0] + w / 2 + 1, center[1] + h / 2 + 1)


def _place(px: np.ndarray, label: str, kind: str | None, above: bool,
           placed: list[tuple[float, float, float, float]], scale: float,
           line_h: float) -> tuple[float, float]:
    """Label centre inside the member's extent that does not collide with earlier labels."""
    cx, cy = px.mean(axis=0)
    lo, hi = px[:, 1].min() + line_h, px[:, 1].max() - line_h
    for step in (0, 1, -1, 2, -2, 3, -3, 4, -4):
        y = float(np.clip(cy + step * 2.5 * line_h, min(lo, cy), max(hi, cy)))
        boxes = [_box(label, (cx, y), scale)]
        if kind:
            boxes.append(_box(kind, (cx, y - line_h if above else y + line_h), scale))
        if not any(b[0] < p[2] and p[0] < b[2] and b[1] < p[3] and p[1] < b[3]
                   for b in boxes for p in placed):
            placed.extend(boxes)
            return float(cx), y
    placed.extend([_box(label, (cx, cy), scale)])
    return float(cx), float(cy)


def render_design_image(design: Design, transform: ImageTransform | None = None) -> np.ndarray:
    """RGB design image of every component in its type colour, labelled as in Appendix A."""
    t = transform or design_image_transform(design)
    img = np.full((t.height, t.width, 3), 255, dtype=np.uint8)
    scale = max(0.3, min(0.5, t.px_per_inch / 10))
    comps = list(design.components)
    drawn: set[tuple] = set()
    braces = [c for c in comps if c.type == "diagonal_brace"]
    for c in [c for c in comps if c.type != "diagonal_brace"] + braces:
        key = tuple(np.round(np.array(c.geometry.corners), 3).ravel())
        if key in drawn:
            continue  # stacked plies share one footprint; only the top one is seen
        drawn.add(key)
        poly = np.round(t.to_px(np.array(c.geometry.corners))).astype(np.int32)
        color = TYPE_COLORS[c.type]
        if c.type == "diagonal_brace":
            over = img.copy()
            cv2.fillPoly(over, [poly], color)
            img[:] = cv2.addWeighted(over, 0.65, img, 0.35, 0)
        else:
            cv2.fillPoly(img, [poly], color)
        cv2.polylines(img, [poly], True, (0, 0, 0), 1, cv2.LINE_AA)
    groups: dict[str, list[Component]] = {}
    for c in comps:
        if c.layer.group_id:
            groups.setdefault(c.layer.group_id, []).append(c)
    done: set[str] = set()
    placed: list[tuple[float, float, float, float]] = []
    line_h = 14 * scale / 0.4
    for i, c in enumerate(comps):
        if c.layer.group_id:
            if c.layer.group_id in done:
                continue
            done.add(c.layer.group_id)
            members = groups[c.layer.group_id]
            pts = np.concatenate([np.array(m.geometry.corners) for m in members])
        else:
            pts = np.array(c.geometry.corners)
        label = _label(c, i)
        kind = {"stud": "Stud", "king_stud": "King Stud", "trimmer": "Trimmer"}.get(c.type)
        px = t.to_px(pts)
        cx, cy = _place(px, label, kind, c.type == "stud", placed, scale, line_h)
        _text(img, label, (cx, cy), (0, 0, 0), scale)
        if kind:
            _text(img, kind, (cx, cy - line_h if c.type == "stud" else cy + line_h), RED, scale)
    title = f"{design.frame_id}_{len(comps)} components"
    _text(img, title, (t.width / 2, t.margin_px / 2), (0, 0, 0), scale)
    return img


def write_design_image(design: Design, path) -> None:
    """Render and save design.png."""
    img = render_design_image(design)
    if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise OSError(f"cannot write {path}")
