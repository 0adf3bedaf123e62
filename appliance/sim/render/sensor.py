"""The camera's imperfections: colour pipeline artefacts and RealSense-like depth errors."""

from __future__ import annotations

import cv2
import numpy as np

# Stereo parameters per setting: D435 indoors, D455 outdoors (baseline m, subpixel error px).
STEREO = {"indoor": (0.050, 0.05), "outdoor": (0.095, 0.08)}


def depth_sigma(z: np.ndarray | float, fx: float, setting: str) -> np.ndarray | float:
    """RealSense depth RMS error at range z: z^2 * subpixel / (fx * baseline) (about 2 cm at 3.8 m)."""
    baseline, subpixel = STEREO[setting]
    return np.asarray(z) ** 2 * subpixel / (fx * baseline)


def _smooth_noise(rng: np.random.Generator, h: int, w: int, scale: int) -> np.ndarray:
    """Unit-std spatially correlated noise (low-res normal noise, upsampled)."""
    small = rng.standard_normal((h // scale + 2, w // scale + 2)).astype(np.float32)
    big = cv2.resize(small, (w + 2 * scale, h + 2 * scale), interpolation=cv2.INTER_CUBIC)
    big = big[scale:scale + h, scale:scale + w]
    return big / (big.std() + 1e-6)


def color_pipeline(linear: np.ndarray, rng: np.random.Generator, exposure: float,
                   wb: np.ndarray, effects: bool) -> np.ndarray:
    """Exposure, white balance, vignetting, blur, sensor noise, JPEG: float image -> uint8 RGB."""
    h, w = linear.shape[:2]
    img = linear * (exposure * wb).astype(np.float32)
    if effects:
        yy = (np.arange(h, dtype=np.float32) - h / 2) / (h / 2)
        xx = (np.arange(w, dtype=np.float32) - w / 2) / (w / 2)
        vig = 1.0 - rng.uniform(0.10, 0.25) * (xx[None, :] ** 2 * 0.6 + yy[:, None] ** 2 * 0.4)
        img *= vig[..., None]
    img = np.clip(img, 0.0, 1.0)
    out = (img * 255.0).astype(np.uint8)
    if not effects:
        return out
    sigma = float(rng.uniform(0.5, 1.1))
    out = cv2.GaussianBlur(out, (0, 0), sigma)
    noise = rng.standard_normal((h, w), dtype=np.float32) * rng.uniform(1.5, 3.5)
    chroma = rng.standard_normal((h // 2, w // 2, 3), dtype=np.float32) * rng.uniform(0.8, 2.0)
    chroma = cv2.resize(chroma, (w, h), interpolation=cv2.INTER_NEAREST)
    out = np.clip(out.astype(np.float32) + noise[..., None] + chroma, 0, 255).astype(np.uint8)
    quality = int(rng.integers(68, 93))
    ok, buf = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    if ok:
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1]
    return np.ascontiguousarray(out)


def depth_pipeline(z: np.ndarray, rng: np.random.Generator, fx: float, setting: str,
                   depth_scale: float, effects: bool, glare: np.ndarray | None = None,
                   dark: np.ndarray | None = None) -> np.ndarray:
    """True camera-z (metres, inf = nothing) to a RealSense-like uint16 depth image."""
    h, w = z.shape
    zt = np.where(np.isfinite(z), z, 0).astype(np.float32)
    if not effects:
        return np.clip(np.round(zt / depth_scale), 0, 65535).astype(np.uint16)
    baseline, _ = STEREO[setting]
    # Stereo occlusion band: background just left of a nearer object is unseen by one imager.
    invalid = np.zeros((h, w), bool)
    disp = np.where(zt > 0, fx * baseline / np.maximum(zt, 1e-3), 0)
    seen = disp[disp > 0]
    span = float(seen.max() - seen.min()) if seen.size else 0.0
    for s in range(1, min(int(np.ceil(span)), 12)):
        right = np.empty_like(disp)
        right[:, :-s] = disp[:, s:]
        right[:, -s:] = 0
        invalid |= (right - disp) > s
    # Edges: holes and flying pixels (depth mixed between the two sides).
    zmax = cv2.dilate(zt, np.ones((3, 3), np.uint8))
    zmin = cv2.erode(zt, np.ones((3, 3), np.uint8))
    edge = (zmax - zmin) > 0.04
    r = rng.random((h, w), dtype=np.float32)
    holes = invalid | (edge & (r < 0.35))
    flying = edge & (r >= 0.35) & (r < 0.6)
    mix = rng.random((h, w), dtype=np.float32)
    zt = np.where(flying, zmin + (zmax - zmin) * mix, zt)
    sigma = depth_sigma(zt, fx, setting).astype(np.float32)
    noise = 0.8 * _smooth_noise(rng, h, w, 4) + 0.6 * rng.standard_normal((h, w), dtype=np.float32)
    if dark is not None:
        noise *= 1.0 + 1.5 * dark
        holes |= dark & (r > 0.97)
    zt = zt + sigma * noise
    if glare is not None:
        holes |= glare
    holes |= rng.random((h, w), dtype=np.float32) < 0.004  # sparse dropouts
    band = int(round(fx * baseline / 4.0))  # left-edge band the right imager cannot see
    holes[:, :band] = True
    zt[holes] = 0
    # Colour / depth misregistration of a pixel or two.
    dx, dy = int(rng.integers(-2, 3)), int(rng.integers(-1, 2))
    if dx or dy:
        M = np.float32([[1, 0, dx], [0, 1, dy]])
        zt = cv2.warpAffine(zt, M, (w, h), flags=cv2.INTER_NEAREST, borderValue=0)
    return np.clip(np.round(zt / depth_scale), 0, 65535).astype(np.uint16)
