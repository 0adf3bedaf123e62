"""`profile="auto"`: decide indoor or outdoor from the frame itself, with a confidence.

The decision is a small logistic regression over physical cues a real site also shows
(weights in ``PerceptionSettings.auto_profile``, fitted offline by
``tests/bench/fit_profile.py`` on rendered frames and scored on held-out seeds):

- ``band``: width of the always-invalid depth band at the image's left edge over fx. The
  band is the part of the left imager's view the right imager cannot see; it scales with
  the stereo baseline (D435 50 mm indoors, D455 95 mm outdoors).
- ``drop_m`` / ``ground_share``: how far below the table the surrounding ground lies and
  how much of it is seen (a shop floor under a 0.8 m table vs. a tarp under low trestles).
- ``ground_match``: colour difference between the table top and the ground (one tarp under
  and around the frame outdoors; plywood or steel over concrete indoors), small = outdoor.
- ``shadow_blue``: how much bluer the table's shadows are than its lit parts. A shadow
  under the sun is lit by the blue sky; under lamps it is lit by the same lamps.
- ``noise``: depth noise on the table plane over z^2/fx (subpixel error over baseline).
- ``glare``: share of saturated colour pixels (sun glints).

Exposure-dependent cues (brightness) are deliberately absent: auto-exposure hides them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from appliance.camera.frame import Frame
from appliance.perception.settings import AutoProfileSettings

CUES = ("band", "drop_m", "ground_share", "ground_match", "shadow_blue", "noise", "glare")
STEP = 4  # cues are measured on every 4th pixel (320 x 180 for a 1280 x 720 frame)


@dataclass
class ProfileDecision:
    """The chosen profile, P(outdoor) and whether the classifier was sure."""

    profile: str
    p_outdoor: float
    sure: bool
    cues: dict[str, float]


def _left_band(depth: np.ndarray) -> int:
    """Leading columns (full resolution) where nearly every row has no depth."""
    invalid = (depth == 0).mean(axis=0) >= 0.97
    n = int(np.argmin(invalid)) if not invalid.all() else invalid.size
    return n


def _heights(frame: Frame) -> tuple[np.ndarray, np.ndarray, float]:
    """Height above the table (m, NaN = no depth) on the subsampled grid; camera range z."""
    from appliance.perception.geometry import height_above_table

    K = frame.camera.K().copy()
    K[0, :] /= STEP
    K[1, :] /= STEP
    depth = frame.depth_m()[::STEP, ::STEP]
    h = height_above_table(depth, K, frame.camera.T())
    z = float(np.median(depth[depth > 0])) if (depth > 0).any() else 3.8
    return h, depth, z


def profile_cues(frame: Frame) -> dict[str, float]:
    """The cues of :data:`CUES` for one frame (NaN: not measurable in this frame)."""
    import cv2

    h, depth, z = _heights(frame)
    fx = frame.camera.fx
    small = np.ascontiguousarray(frame.color[::STEP, ::STEP])
    rgb = small.astype(np.float32) + 1.0
    lab = cv2.cvtColor(small.astype(np.float32) * np.float32(1 / 255), cv2.COLOR_RGB2Lab)
    ok = np.isfinite(h)
    n_ok = max(int(ok.sum()), 1)
    hv = np.where(ok, h, 0.0)
    ground = ok & (hv < -0.08) & (hv > -3.0)
    table = ok & (np.abs(hv) < 0.012)
    cues: dict[str, float] = {"band": _left_band(frame.depth) / fx}
    cues["ground_share"] = float(ground.sum()) / n_ok
    if ground.sum() >= 50:
        cues["drop_m"] = float(-np.median(hv[ground]))
    else:
        cues["drop_m"] = math.nan
    if ground.sum() >= 50 and table.sum() >= 50:
        d = np.median(lab[ground], axis=0) - np.median(lab[table], axis=0)
        # Chroma differences count double (a tarp's colour, not its shading).
        cues["ground_match"] = float(math.hypot(d[0], 2 * math.hypot(d[1], d[2])))
    else:
        cues["ground_match"] = math.nan
    cues["shadow_blue"] = _shadow_blue(rgb, table)
    cues["noise"] = _plane_noise(h, ok & (np.abs(hv) < 0.03)) / (z * z / fx)
    cues["glare"] = float(np.mean(small.max(axis=2) >= 250))
    return cues


def _shadow_blue(rgb: np.ndarray, table: np.ndarray) -> float:
    """log(B/R) of the table's darkest fifth minus that of its brightest half (blue shadows)."""
    if table.sum() < 200:
        return math.nan
    px = rgb[table]
    lum = px.sum(axis=1)
    sat = px.max(axis=1) >= 250
    px, lum = px[~sat], lum[~sat]
    if lum.size < 200:
        return math.nan
    br = np.log(px[:, 2] / px[:, 0])
    lo, mid = np.percentile(lum, [20, 50])
    dark, lit = lum <= lo, lum >= mid
    # Only a real shadow counts: the dark fifth must be clearly darker than the lit half.
    contrast = float(np.median(lum[lit]) / max(float(np.median(lum[dark])), 1.0))
    if contrast < 1.3:
        return 0.0
    return float(np.median(br[dark]) - np.median(br[lit]))


def _plane_noise(h: np.ndarray, table: np.ndarray) -> float:
    """Robust std (m) of the table-plane height (``table``: near z = 0) about a 5x5 median."""
    import cv2

    if table.sum() < 200:
        return math.nan
    filled = np.where(table, h, 0.0).astype(np.float32)
    local = cv2.medianBlur(filled, 5)
    inner = cv2.erode(table.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    if inner.sum() < 100:
        return math.nan
    r = (filled - local)[inner]
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def classify(cues: dict[str, float], settings: AutoProfileSettings) -> ProfileDecision:
    """Logistic regression P(outdoor) over standardised cues; unsure -> the safer profile."""
    x = np.array([cues[k] for k in settings.cues], float)
    zs = (x - np.array(settings.mean)) / np.maximum(np.array(settings.scale), 1e-9)
    zs = np.nan_to_num(zs, nan=0.0)  # a cue the frame cannot show counts as the average
    logit = float(settings.bias + np.dot(np.array(settings.weights), zs))
    p = 1.0 / (1.0 + math.exp(-max(min(logit, 40.0), -40.0)))
    sure = abs(p - 0.5) >= settings.margin
    if sure:
        profile = "outdoor" if p > 0.5 else "indoor"
    else:
        profile = settings.unsure
    return ProfileDecision(profile, p, sure, cues)


def detect_profile(frame: Frame, settings: AutoProfileSettings | None = None) -> ProfileDecision:
    """'outdoor' or 'indoor' for one frame, with P(outdoor) and whether it is sure."""
    settings = settings or AutoProfileSettings()
    return classify(profile_cues(frame), settings)
