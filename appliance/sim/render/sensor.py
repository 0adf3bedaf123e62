"""The camera's imperfections: colour pipeline artefacts and RealSense-like depth errors."""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

# Stereo parameters per setting: D435 indoors, D455 outdoors (baseline m, subpixel error px;
# ~0.08 px is the figure commonly quoted for both).
STEREO = {"indoor": (0.050, 0.08), "outdoor": (0.095, 0.08)}


def depth_sigma(z: np.ndarray | float, fx: float, setting: str,
                subpixel: float | None = None) -> np.ndarray | float:
    """RealSense depth RMS error at range z: z^2 * subpixel / (fx * baseline) (about 2 cm at
    3.8 m for the D455, 3.6 cm for the D435); ``subpixel`` overrides the setting's figure."""
    baseline, default = STEREO[setting]
    return np.asarray(z) ** 2 * (default if subpixel is None else subpixel) / (fx * baseline)


def _smooth_noise(rng: np.random.Generator, h: int, w: int, scale: int) -> np.ndarray:
    """Unit-std spatially correlated noise (low-res normal noise, upsampled)."""
    small = rng.standard_normal((h // scale + 2, w // scale + 2)).astype(np.float32)
    big = cv2.resize(small, (w + 2 * scale, h + 2 * scale), interpolation=cv2.INTER_CUBIC)
    big = big[scale:scale + h, scale:scale + w]
    _, std = cv2.meanStdDev(big)
    return big * np.float32(1.0 / (float(std[0, 0]) + 1e-6))


TILE_PAD = 96  # noise tiles are this much larger than the frame: random crops + flips per frame


@lru_cache(maxsize=8)
def _noise_tile(kind: str, shape: tuple[int, ...]) -> np.ndarray:
    """A fixed-seed field of standard normal ("normal") or uniform [0, 1) ("uniform") float32 noise."""
    rng = np.random.default_rng([sum(map(ord, kind)), *shape])
    if kind.startswith("uniform"):
        return rng.random(shape, dtype=np.float32)
    return rng.standard_normal(shape, dtype=np.float32)


def noise_field(rng: np.random.Generator, kind: str, h: int, w: int, channels: int = 0) -> np.ndarray:
    """An (h, w[, channels]) crop of a precomputed noise tile at a random offset and flip (a view)."""
    shape = (h + TILE_PAD, w + TILE_PAD) + ((channels,) if channels else ())
    tile = _noise_tile(kind, shape)
    oy, ox, flip = (int(v) for v in rng.integers(0, [TILE_PAD, TILE_PAD, 4]))
    crop = tile[oy:oy + h, ox:ox + w]
    if flip & 1:
        crop = crop[::-1]
    if flip & 2:
        crop = crop[:, ::-1]
    return crop


def color_pipeline(linear: list[np.ndarray], rng: np.random.Generator, exposure: float,
                   wb: np.ndarray, effects: bool) -> np.ndarray:
    """Exposure, white balance, vignetting, blur, sensor noise, JPEG: RGB float planes -> uint8 RGB."""
    h, w = linear[0].shape
    gain = (exposure * wb).astype(np.float32) * np.float32(255.0)
    vig = None
    if effects:
        vig = _vignette_base(h, w) * np.float32(-rng.uniform(0.10, 0.25))
        vig += np.float32(1.0)
    for c, plane in enumerate(linear):
        if vig is not None:
            np.multiply(plane, vig, out=plane)
        plane *= gain[c]
    img = cv2.merge(linear)
    # floor(clip(x, 0, 255)) as uint8 (x >= 0): saturating round of x - 0.5
    out = cv2.convertScaleAbs(img, alpha=1.0, beta=-0.5)
    if not effects:
        return out
    sigma = float(rng.uniform(0.5, 1.1))
    out = cv2.GaussianBlur(out, (0, 0), sigma)
    lum_sigma = float(rng.uniform(1.5, 3.5))
    chroma_sigma = float(rng.uniform(0.8, 2.0))
    chroma = noise_field(rng, "normal-chroma", h // 2, w // 2, 3) * np.float32(chroma_sigma)
    noise = cv2.resize(chroma, (w, h), interpolation=cv2.INTER_NEAREST)
    lum = noise_field(rng, "normal-luma", h, w) * np.float32(lum_sigma)
    lum -= np.float32(0.5)  # the sum is rounded, not floored
    noise += lum[..., None]
    out = cv2.add(out, noise, dtype=cv2.CV_8U)  # saturating
    quality = int(rng.integers(68, 93))
    ok, buf = cv2.imencode(".jpg", out[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
    if decoded is not None:
        out = decoded[:, :, ::-1]
    return np.ascontiguousarray(out)


@lru_cache(maxsize=2)
def _vignette_base(h: int, w: int) -> np.ndarray:
    """0.6 x^2 + 0.4 y^2 over the image, x and y in -1..1 from the centre."""
    yy = (np.arange(h, dtype=np.float32) - h / 2) / (h / 2)
    xx = (np.arange(w, dtype=np.float32) - w / 2) / (w / 2)
    base = xx[None, :] ** 2 * np.float32(0.6) + yy[:, None] ** 2 * np.float32(0.4)
    base.setflags(write=False)
    return base


def _stereo_occlusion(disp: np.ndarray) -> np.ndarray:
    """Pixels the second imager cannot see: some pixel s to the right is more than s px nearer.

    disp[x + s] - disp[x] > s  <=>  q[x + s] > q[x] with q = disp - x, so one running maximum
    of q over the next ``span`` pixels (a one-row dilation) finds them all.
    """
    h, w = disp.shape
    pos = disp > 0
    if not pos.any():
        return np.zeros((h, w), bool)
    lo, hi, _, _ = cv2.minMaxLoc(disp, mask=pos.view(np.uint8))
    steps = min(int(np.ceil(hi - lo)), 12)
    if steps < 2:
        return np.zeros((h, w), bool)
    q = disp - np.arange(w, dtype=np.float32)[None, :]
    kernel = np.ones((1, steps), np.uint8)
    kernel[0, 0] = 0  # offsets 1 .. steps - 1
    ahead = cv2.dilate(q, kernel, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=-1e9)
    return ahead > q


def depth_pipeline(z: np.ndarray, rng: np.random.Generator, fx: float, setting: str,
                   depth_scale: float, effects: bool, glare: np.ndarray | None = None,
                   dark: np.ndarray | None = None, subpixel: float | None = None) -> np.ndarray:
    """True camera-z (metres, 0 or inf = nothing) to a RealSense-like uint16 depth image
    (``subpixel``: the stereo matcher's error in px, None = the setting's figure)."""
    h, w = z.shape
    zt: np.ndarray = np.where(np.isfinite(z), z, np.float32(0)).astype(np.float32)
    if not effects:
        return np.clip(np.round(zt / depth_scale), 0, 65535).astype(np.uint16)
    baseline, _ = STEREO[setting]
    # Stereo occlusion band: background just left of a nearer object is unseen by one imager.
    disp = np.divide(np.float32(fx * baseline), np.maximum(zt, np.float32(1e-3)))
    disp[zt <= 0] = 0
    holes = _stereo_occlusion(disp)
    # Edges: holes and flying pixels (depth mixed between the two sides).
    zmax = cv2.dilate(zt, np.ones((3, 3), np.uint8))
    zmin = cv2.erode(zt, np.ones((3, 3), np.uint8))
    spread = zmax - zmin
    edge = spread > 0.04
    r = noise_field(rng, "uniform", h, w)
    holes |= edge & (r < 0.35)
    flying = edge & (r >= 0.35) & (r < 0.6)
    fr, fc = np.nonzero(flying)
    zt[fr, fc] = zmin[fr, fc] + spread[fr, fc] * rng.random(fr.size, dtype=np.float32)
    subpixel = STEREO[setting][1] if subpixel is None else subpixel
    sigma = zt * zt
    sigma *= np.float32(subpixel / (fx * baseline))  # depth_sigma(zt)
    noise = noise_field(rng, "normal-depth", h, w) * np.float32(0.6)
    cv2.scaleAdd(_smooth_noise(rng, h, w, 4), 0.8, noise, dst=noise)
    if dark is not None:
        np.multiply(noise, np.float32(2.5), out=noise, where=dark)
        holes |= dark & (r > 0.97)
    noise *= sigma
    zt += noise
    if glare is not None:
        holes |= glare
    drops = rng.integers(0, h * w, rng.binomial(h * w, 0.004))  # sparse dropouts
    holes.reshape(-1)[drops] = True
    band = int(round(fx * baseline / 4.0))  # left-edge band the right imager cannot see
    holes[:, :band] = True
    zt[holes] = 0
    # Colour / depth misregistration of a pixel or two.
    dx, dy = int(rng.integers(-2, 3)), int(rng.integers(-1, 2))
    if dx or dy:
        M = np.array([[1, 0, dx], [0, 1, dy]], np.float32)
        zt = cv2.warpAffine(zt, M, (w, h), flags=cv2.INTER_NEAREST, borderValue=0)
    zt *= np.float32(1.0 / depth_scale)
    np.rint(zt, out=zt)
    return np.clip(zt, 0, 65535, out=zt).astype(np.uint16)
