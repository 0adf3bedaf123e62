"""The perception image (paper Appendix A): labelled rectangles P0..Pn on the design's canvas.

Colours cycle by index modulo 10 and carry no meaning; the rectangles are drawn with the
design image's own transform so the Match agent can lay one image over the other.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from appliance.design.model import Design
from appliance.perception.model import Perception

if TYPE_CHECKING:
    from appliance.design.image import ImageTransform

#: ten distinct colours (RGB), cycled by rectangle index
PALETTE: tuple[tuple[int, int, int], ...] = (
    (230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180),
    (70, 240, 240), (240, 50, 230), (170, 110, 40), (128, 128, 0), (0, 0, 128),
)


def image_transform(design: Design, px_per_inch: float = 4.0, margin_px: int = 40) -> ImageTransform:
    """The design image's transform (appliance.design.image), shared by all three images."""
    from appliance.design.image import design_image_transform

    return design_image_transform(design, px_per_inch=px_per_inch, margin_px=margin_px)


def rectangle_color(index: int) -> tuple[int, int, int]:
    """The colour of rectangle P<index> (cycle of 10)."""
    return PALETTE[index % len(PALETTE)]


def render_perception_image(design: Design, perception: Perception,
                            transform: ImageTransform | None = None,
                            background: np.ndarray | None = None) -> np.ndarray:
    """RGB image of the perception rectangles, labelled P0..Pn, in the design image's frame."""
    import cv2

    tf = transform or image_transform(design)
    if background is not None and background.shape[:2] == (tf.height, tf.width):
        img: np.ndarray = (background.astype(np.float32) * 0.35 + 255 * 0.65).astype(np.uint8)
    else:
        img = np.full((tf.height, tf.width, 3), 255, np.uint8)
    # The design outline, faint, so misplacements are visible at a glance.
    for comp in design.components:
        pts = np.round(tf.to_px(np.asarray(comp.geometry.corners))).astype(np.int32)
        cv2.polylines(img, [pts], True, (215, 215, 215), 1, cv2.LINE_AA)
    scale = max(0.35, min(0.6, tf.width / 2400))
    for rect in perception.rectangles:
        index = int(rect.id[1:])
        color = rectangle_color(index)
        pts = np.round(tf.to_px(np.asarray(rect.corners))).astype(np.int32)
        overlay = img.copy()
        cv2.fillPoly(overlay, [pts], color)
        img = cv2.addWeighted(overlay, 0.35, img, 0.65, 0)
        cv2.polylines(img, [pts], True, color, 2, cv2.LINE_AA)
    for rect in perception.rectangles:  # labels last, so no fill covers them
        color = rectangle_color(int(rect.id[1:]))
        cx, cy = tf.to_px(np.asarray([rect.center]))[0]
        (tw, th), _ = cv2.getTextSize(rect.id, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        org = (int(cx - tw / 2), int(cy + th / 2))
        cv2.rectangle(img, (org[0] - 2, org[1] - th - 2), (org[0] + tw + 2, org[1] + 3),
                      (255, 255, 255), -1)
        cv2.putText(img, rect.id, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)
    return img
