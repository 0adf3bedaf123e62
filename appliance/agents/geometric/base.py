"""The geometric agent's "Base" configuration: the raw RGB frame instead of perception.

In the paper's Base row the agent gets the raw scene photo and the design image, without
the design-aligned rectangles. What a deterministic agent can honestly do with that is to
project each design footprint into the photo with the camera calibration and ask whether
the colour there looks like lumber. It uses no depth, no rectangles and no perception
evidence, so it cannot tell a member from a plywood table or a board lying nearby.
"""

from __future__ import annotations

import cv2
import numpy as np

from appliance.agents.geometric.geometry import project
from appliance.agents.schemas import ComponentMatch, MatchReply
from appliance.camera.frame import Frame
from appliance.design.model import Component, Design

# OpenCV HSV (H in 0..180): pale yellow-brown wood.
HUE = (8, 32)
SAT = (35, 180)
VAL_MIN = 100


def _samples(c: Component, along: int = 24, across: int = 3) -> np.ndarray:
    """Points inside a footprint, spread over its length and width."""
    corners = np.asarray(c.geometry.corners, dtype=float)
    a, b, d = corners[0], corners[1], corners[3]
    s = (np.arange(along) + 0.5) / along
    t = (np.arange(across) + 0.5) / across
    ss, tt = np.meshgrid(s, t)
    pts = a + ss.reshape(-1, 1) * (b - a) + tt.reshape(-1, 1) * (d - a)
    return pts


def lumber_share(frame: Frame, c: Component) -> float:
    """Share of a footprint's projected samples whose colour looks like lumber."""
    px = project(frame.camera, _samples(c), float(c.geometry.z_range[1]))
    h, w = frame.color.shape[:2]
    u, v = np.round(px[:, 0]).astype(int), np.round(px[:, 1]).astype(int)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not ok.any():
        return 0.0
    rgb = frame.color[v[ok], u[ok]].reshape(-1, 1, 3).astype(np.uint8)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).reshape(-1, 3)
    wood = ((hsv[:, 0] >= HUE[0]) & (hsv[:, 0] <= HUE[1]) & (hsv[:, 1] >= SAT[0])
            & (hsv[:, 1] <= SAT[1]) & (hsv[:, 2] >= VAL_MIN))
    return float(wood.mean())


def base_match(design: Design, frame: Frame | None, threshold: float = 0.6) -> MatchReply:
    """Decide every member from the raw colour at its projected footprint only."""
    matches = []
    for index, c in enumerate(design.components):
        if frame is None:
            share, why = 0.0, "no raw frame given"
        else:
            share = lumber_share(frame, c)
            why = f"raw RGB: {share:.0%} of its projected footprint looks like lumber"
        status = "partial_match" if share >= threshold else "not_matched"
        matches.append(ComponentMatch(component_id=c.component_id, match_status=status,
                                      matched_to=None, design_rectangle_id=f"rect_{index:03d}",
                                      reason=why))
    return MatchReply(filtered_rectangles=[], component_matches=matches)
