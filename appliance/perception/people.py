"""People over the frame: what stands well above every member's top in the height surface.

Where a person leans over or reaches in (arms, hands, a tool held up), the height surface over
the table is well above every member top. Each such blob big enough to be a hand becomes a box
in design inches (`Perception.people`); `appliance.execution.people` turns them into regions
the planner keeps the robots out of.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: a blob this much above the highest member top is a person or an arm, metres
ABOVE_TOPS_M = 0.12


def people_boxes(surface_m: Any, raster: Any, tops_m: Sequence[float], region: Any = None,
                 min_area_in2: float = 6.0) -> list[list[float]]:
    """Boxes [x0, y0, x1, y1] (design inches) of what stands well above the members' tops."""
    import cv2
    import numpy as np

    high = np.nan_to_num(surface_m, nan=0.0) > max(tops_m) + ABOVE_TOPS_M
    if region is not None:
        high &= region
    count, _, stats, _ = cv2.connectedComponentsWithStats(high.astype(np.uint8), connectivity=8)
    ppi = float(raster.px_per_inch)
    boxes = []
    for i in range(1, count):
        x, y, w, h, area = (int(v) for v in stats[i])
        if area / (ppi * ppi) < min_area_in2:
            continue
        corners = raster.to_design(np.array([[x, y], [x + w, y + h]], float))
        xs, ys = sorted(corners[:, 0]), sorted(corners[:, 1])
        boxes.append([round(float(v), 2) for v in (xs[0], ys[0], xs[1], ys[1])])
    return boxes
