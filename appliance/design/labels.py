"""Drawing text: labels attached to one member, and notes that speak for the wall.

A text whose insertion point lies on a member, or within ``reach`` of it, labels that
member (the nearest one; the smaller one on a tie). Every other text (title block,
general notes) is a note about the whole wall.
"""

from __future__ import annotations

import numpy as np

from appliance.design.members import Member
from appliance.design.reader import Drawing


def attach(members: list[Member], drawing: Drawing, scale: float,
           reach: float = 3.0) -> tuple[dict[int, list[str]], list[str]]:
    """(member index -> its labels, the notes) for the drawing's texts, in inches."""
    labels: dict[int, list[str]] = {}
    notes: list[str] = []
    if not members:
        return labels, [t for t, _ in drawing.texts]
    boxes = np.array([[*m.corners.min(axis=0), *m.corners.max(axis=0)] for m in members])
    areas = np.prod(boxes[:, 2:] - boxes[:, :2], axis=1)
    for (text, _), point in zip(drawing.texts, drawing.text_points, strict=True):
        if not text.strip():
            continue
        p = np.array(point, dtype=float) * scale
        dx = np.maximum(np.maximum(boxes[:, 0] - p[0], p[0] - boxes[:, 2]), 0.0)
        dy = np.maximum(np.maximum(boxes[:, 1] - p[1], p[1] - boxes[:, 3]), 0.0)
        dist = np.hypot(dx, dy)
        best = int(np.lexsort((areas, dist))[0])
        if dist[best] <= reach:
            labels.setdefault(best, []).append(text)
        else:
            notes.append(text)
    return labels, notes
