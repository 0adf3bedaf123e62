"""Multimodal segmentation (paper Sec. III-C-2, IV-B): CIELAB + position + height, K-means.

Each cell becomes ``[L, a, b, wx*x, wy*y, wz*z]`` (x, y normalised raster coordinates, z the
height above the table normalised by the tallest member top). K-means groups the cells and
a scoring rule rates the clusters from colour, depth and position (``paper.py`` selects).
Every function is a pure function on arrays.
"""

from __future__ import annotations

import numpy as np

from appliance.perception.settings import ProfileWeights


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
