"""`profile="auto"`: decide indoor or outdoor from the frame itself.

Outdoor frames (sun, tarp) differ from indoor ones (lamps, concrete, plywood) in ways that do
not depend on one renderer's colours: hard, bright light with blown-out glare, a strongly
coloured single-tone background, and more depth dropouts from sunlight on the stereo pair.
"""

from __future__ import annotations

import numpy as np


def profile_cues(lab: np.ndarray, height: np.ndarray, background: np.ndarray) -> dict[str, float]:
    """The cues the decision uses, measured on the background (table, floor, tarp)."""
    step = 4
    bg = background[::step, ::step]
    if bg.sum() < 200:
        bg = np.ones_like(bg)
    lab_s = lab[::step, ::step][bg]
    h = height[::step, ::step][bg]
    chroma = np.hypot(lab_s[:, 1], lab_s[:, 2])
    L_all = lab[::step, ::step, 0]
    return {
        "glare": float(np.mean(L_all > 97.0)),
        "bright": float(np.median(L_all)),
        "bg_chroma": float(np.median(chroma)),
        "bg_uniform": float(np.std(lab_s[:, 1]) + np.std(lab_s[:, 2])),
        "no_depth": float(np.mean(~np.isfinite(h))),
    }


def detect_profile(lab: np.ndarray, height: np.ndarray, background: np.ndarray) -> str:
    """'outdoor' or 'indoor' for one frame (votes of the cues in :func:`profile_cues`)."""
    c = profile_cues(lab, height, background)
    votes = 0
    votes += c["glare"] > 0.004
    votes += c["bg_chroma"] > 18.0
    votes += c["no_depth"] > 0.06
    votes += c["bright"] > 72.0
    votes += c["bg_uniform"] < 9.0  # one tarp colour, not stained concrete and plywood
    return "outdoor" if votes >= 2 else "indoor"
