"""Multimodal segmentation (paper Sec. III-C-2, IV-B): CIELAB + position + height, K-means.

Each pixel becomes ``[L, a, b, wx*x, wy*y, wz*z]`` (x, y normalised image coordinates, z the
height above the table normalised by the tallest member top). K-means groups the pixels and
a scoring rule picks the lumber clusters from colour, depth and position. Every function is
a pure function on arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.perception.settings import ProfileWeights


@dataclass
class Segmentation:
    """The lumber mask and how it was chosen."""

    mask: np.ndarray  # bool (H, W)
    centres: np.ndarray  # (K, 6) K-means centres in feature space
    scores: np.ndarray  # (K,) cluster scores
    selected: list[int]


def lab_image(rgb: np.ndarray) -> np.ndarray:
    """CIELAB float32 image (L 0..100, a/b about -100..100) of an RGB uint8 image."""
    import cv2

    return cv2.cvtColor(rgb.astype(np.float32) * np.float32(1 / 255), cv2.COLOR_RGB2Lab)


def lumber_like(lab: np.ndarray) -> np.ndarray:
    """A broad prior for lumber colour: light-to-mid, warm, yellowish (any wood, any light)."""
    L, a, b = lab[..., 0], lab[..., 1], lab[..., 2]
    return (L > 28) & (b > 7) & (a > -8) & (a < 32) & (b > 0.6 * a)


def fill_holes(height: np.ndarray, ksize: int = 9) -> np.ndarray:
    """Fill missing heights (NaN) from their valid neighbours (normalised box filter)."""
    import cv2

    valid = np.isfinite(height)
    if valid.all():
        return height
    h0 = np.where(valid, height, 0).astype(np.float32)
    num = cv2.boxFilter(h0, -1, (ksize, ksize), normalize=False)
    den = cv2.boxFilter(valid.astype(np.float32), -1, (ksize, ksize), normalize=False)
    filled = np.where(den > 0, num / np.maximum(den, 1e-6), np.nan)
    return np.where(valid, height, filled).astype(np.float32)


def features(lab: np.ndarray, height_n: np.ndarray, w: ProfileWeights) -> np.ndarray:
    """The 6-D feature of every pixel, (H*W, 6) float32; height_n = height / member top."""
    h, wd = height_n.shape
    ys, xs = np.mgrid[0:h, 0:wd].astype(np.float32)
    z = np.nan_to_num(np.clip(height_n, -1.0, 4.0), nan=0.0)
    f = np.empty((h * wd, 6), np.float32)
    f[:, :3] = lab.reshape(-1, 3) * np.float32(w.color_weight)
    f[:, 3] = (xs / max(wd - 1, 1)).ravel() * w.wx
    f[:, 4] = (ys / max(h - 1, 1)).ravel() * w.wy
    f[:, 5] = z.ravel() * w.wz
    return f


def assign(feats: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Nearest centre of every feature row (squared Euclidean), int32 labels."""
    c = centres.astype(np.float32)
    d = (c * c).sum(axis=1)[None, :] - 2.0 * (feats @ c.T)
    return np.argmin(d, axis=1).astype(np.int32)


def kmeans(feats: np.ndarray, k: int, init: np.ndarray | None = None, iterations: int = 10,
           seed: int = 0) -> np.ndarray:
    """K-means centres of feature rows; starts from ``init`` centres when given."""
    import cv2

    data = np.ascontiguousarray(feats, dtype=np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, iterations, 0.05)
    cv2.setRNGSeed(seed)
    if init is not None and init.shape == (k, data.shape[1]):
        labels = assign(data, init).reshape(-1, 1)
        _, _, centres = cv2.kmeans(data, k, labels, crit, 1, cv2.KMEANS_USE_INITIAL_LABELS)
    else:
        _, _, centres = cv2.kmeans(data, k, None, crit, 1, cv2.KMEANS_PP_CENTERS)
    return centres


def score_clusters(labels: np.ndarray, k: int, at_member_height: np.ndarray,
                   lumber: np.ndarray, on_design: np.ndarray, w: ProfileWeights
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Score each cluster from colour, depth and position; also its member-height share."""
    n = np.bincount(labels, minlength=k).astype(float)
    safe = np.maximum(n, 1)
    depth = np.bincount(labels, weights=at_member_height, minlength=k) / safe
    color = np.bincount(labels, weights=lumber, minlength=k) / safe
    pos = np.bincount(labels, weights=on_design, minlength=k) / safe
    total = w.score_color + w.score_depth + w.score_position or 1.0
    score = (w.score_color * color + w.score_depth * depth + w.score_position * pos) / total
    score[n < 20] = 0.0
    return score, depth


def level_tolerances(tops_m: list[float], tol_m: float) -> list[float]:
    """Per member-top tolerance: at most tol, and under half the gap to the next level."""
    levels = sorted(set(tops_m) | {0.0})
    out = []
    for t in tops_m:
        gap = min((abs(t - o) for o in levels if abs(t - o) > 1e-9), default=tol_m * 4)
        out.append(min(tol_m, 0.45 * gap))
    return out


def member_height_mask(height_m: np.ndarray, tops_m: list[float], tol_m: float) -> np.ndarray:
    """Pixels whose height is near any member top height (NaN -> False)."""
    out = np.zeros(height_m.shape, bool)
    h = np.nan_to_num(height_m, nan=-9.0)
    for t, tol in zip(tops_m, level_tolerances(tops_m, tol_m), strict=True):
        out |= np.abs(h - t) <= tol
    return out


def segment(rgb: np.ndarray, height_m: np.ndarray, region: np.ndarray, on_design: np.ndarray,
            tops_m: list[float], w: ProfileWeights, *, clusters: int = 6, samples: int | None = 6000,
            tol_m: float = 0.04, init: np.ndarray | None = None, seed: int = 0) -> Segmentation:
    """The lumber mask of an RGB + height image (both the same grid), with its clustering.

    ``region`` restricts the work (the table); ``on_design`` marks the design's footprints;
    ``samples`` subsamples the K-means fit (None: every pixel, the paper's variant).
    """
    import cv2

    valid = np.isfinite(height_m)
    top = max(tops_m) if tops_m else 0.14
    # Background suppression: off the table, or far above any member (people, stacks).
    keep = region & ~(valid & (np.nan_to_num(height_m, nan=0) > top + 3 * tol_m + 0.05))
    at_height = member_height_mask(height_m, tops_m, tol_m)
    if w.mask_inconsistent_depth:  # outdoor: only pixels whose depth says "member top"
        keep &= at_height
    filled = fill_holes(height_m)
    lab = lab_image(rgb)
    feats = features(lab, filled / np.float32(top), w)
    idx = np.flatnonzero(keep.ravel())
    k = clusters
    if idx.size < 4 * k:
        return Segmentation(np.zeros(keep.shape, bool), np.zeros((k, 6), np.float32),
                            np.zeros(k), [])
    fit = idx
    if samples is not None and idx.size > samples:
        rng = np.random.default_rng(seed)
        fit = rng.choice(idx, samples, replace=False)
    centres = kmeans(feats[fit], k, init=init, seed=seed)
    # Scoring needs the clusters' make-up, which the fit sample gives; labels are needed
    # only where the mask can end up (member height or no depth): the output is the same.
    fit_labels = assign(feats[fit], centres)
    lumber = lumber_like(lab.reshape(-1, 3)[fit]).astype(float)
    score, depth_share = score_clusters(fit_labels, k, at_height.ravel()[fit].astype(float),
                                        lumber, on_design.ravel()[fit].astype(float), w)
    best = int(np.argmax(score))
    selected = [c for c in range(k) if depth_share[c] >= 0.5 and score[c] >= 0.4]
    if not selected and depth_share[best] >= 0.3:
        selected = [best]
    near_top = cv2.dilate((at_height | ~valid).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    cand = idx[near_top.ravel()[idx]]
    chosen = np.isin(assign(feats[cand], centres), selected)
    mask = np.zeros(keep.size, bool)
    mask[cand[chosen]] = True
    mask = mask.reshape(keep.shape)
    # A member's top face stands at its top height; its side faces (seen obliquely away from
    # the image centre) and flying pixels do not. A strict height test keeps the top face
    # only; closing and a majority vote then smooth the boundary that depth noise frays.
    strict = member_height_mask(height_m, tops_m, min(tol_m, 0.6 * 0.0254))
    mask = (mask & (strict | ~valid)).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    mask = cv2.medianBlur(mask * 255, 5) > 0
    return Segmentation(mask, centres, score, selected)
