"""The state image: design footprints filled when installed, outlined when not, hatched when
inferred by reconciliation (drawn with the design image's transform)."""

from __future__ import annotations

import numpy as np

from appliance.design.image import design_image_transform
from appliance.design.model import TYPE_COLORS, Design
from appliance.state.model import StateResult


def render_state_image(design: Design, state: StateResult, px_per_inch: float = 4.0) -> np.ndarray:
    """RGB image of one state: solid = seen installed, hatched = inferred, outline = missing."""
    import cv2

    tf = design_image_transform(design, px_per_inch=px_per_inch)
    img = np.full((tf.height, tf.width, 3), 255, np.uint8)
    by = {c.component_id: c for c in state.components}
    order = sorted(design.components, key=lambda c: c.type == "diagonal_brace")
    for comp in order:
        s = by.get(comp.component_id)
        poly = np.round(tf.to_px(np.asarray(comp.geometry.corners))).astype(np.int32)
        color = TYPE_COLORS.get(comp.type, (128, 128, 128))
        if s is not None and s.status == "installed":
            if s.match_status == "inferred_installed":
                mask = np.zeros(img.shape[:2], np.uint8)
                cv2.fillPoly(mask, [poly], 1)
                yy, xx = np.indices(mask.shape)
                hatch = (mask > 0) & (((xx + yy) // 4) % 2 == 0)
                img[hatch] = color
            else:
                cv2.fillPoly(img, [poly], color)
            cv2.polylines(img, [poly], True, (0, 0, 0), 1)
        else:
            cv2.polylines(img, [poly], True, (150, 150, 150), 1)
    n_in, n_inf = len(state.installed), sum(
        1 for c in state.components if c.match_status == "inferred_installed")
    cv2.putText(img, f"{n_in} installed ({n_inf} inferred), {len(state.uninstalled)} uninstalled",
                (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return img
