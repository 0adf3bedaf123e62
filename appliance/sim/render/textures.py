"""Procedural texture tiles (wood, plywood, steel, concrete, tarp, markers), cached per variant.

Every tile is generated from a seeded numpy Generator, so a (kind, variant) pair always
gives the same pixels; scenes pick variants and per-object tints from their own seed.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

# Metres per texel of each tile kind (texture coordinates are metres / texel size).
TEXEL_M = {"wood": 0.003, "endgrain": 0.002, "plywood": 0.005, "steel": 0.005,
           "concrete": 0.01, "tarp": 0.01, "paint": 0.004, "marker": 1.0}
VARIANTS = 6


def periodic_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float = 2.0,
                   low_cut: float = 1.0) -> np.ndarray:
    """Tileable 1/f^beta noise, zero mean, unit std (FFT-filtered white noise)."""
    h, w = shape
    white = rng.standard_normal((h, w))
    fy = np.fft.fftfreq(h)[:, None] * h
    fx = np.fft.rfftfreq(w)[None, :] * w
    f = np.sqrt(fx * fx + fy * fy)
    filt = 1.0 / np.maximum(f, low_cut) ** (beta / 2)
    filt[0, 0] = 0
    out = np.fft.irfft2(np.fft.rfft2(white) * filt, s=(h, w))
    return ((out - out.mean()) / (out.std() + 1e-9)).astype(np.float32)


def _rng(kind: str, variant: int) -> np.random.Generator:
    return np.random.default_rng([sum(map(ord, kind)), variant])


@lru_cache(maxsize=64)
def wood(variant: int) -> np.ndarray:
    """A 64 x 2048 texel board tile (rows across the board, columns along the grain)."""
    rng = _rng("wood", variant)
    h, w = 64, 2048
    warp = periodic_noise(rng, (h, w), beta=3.2)
    fine = periodic_noise(rng, (h, w), beta=1.0)
    v = np.arange(h, dtype=np.float32)[:, None]
    u = np.arange(w, dtype=np.float32)[None, :]
    spacing = rng.uniform(3.0, 6.0)
    ring = v / spacing + 1.6 * warp + 0.15 * np.sin(u / rng.uniform(80, 200))
    knot_field = np.zeros((h, w), np.float32)
    for _ in range(int(rng.integers(2, 7))):
        ku, kv = rng.uniform(60, w - 60), rng.uniform(-10, h + 10)
        ru, rv = rng.uniform(5, 16), rng.uniform(4, 10)
        d2 = ((u - ku) / ru) ** 2 + ((v - kv) / rv) ** 2
        ring = ring + 2.5 * np.exp(-d2 / 4.0)
        knot_field = np.maximum(knot_field, np.exp(-d2 * 1.2))
    late = (0.5 + 0.5 * np.sin(2 * np.pi * ring)) ** 4  # thin dark latewood lines
    base = np.array([0.86, 0.72, 0.52], np.float32)
    dark = np.array([0.66, 0.48, 0.30], np.float32)
    k = (0.55 * late + 0.04 * fine)[..., None]
    img = base * (1 - k) + dark * k
    img *= (1.0 + 0.05 * warp)[..., None]
    knot = np.array([0.36, 0.22, 0.11], np.float32)
    kf = np.clip(knot_field * 1.3, 0, 1)[..., None]
    img = img * (1 - kf) + knot * kf
    if rng.random() < 0.35:  # blue-grey sap stain streak
        s0 = rng.uniform(0, w)
        streak = np.exp(-(((u - s0) / rng.uniform(100, 400)) ** 2)) * np.exp(-((v - rng.uniform(0, h)) / 12) ** 2)
        img *= (1 - 0.25 * streak[..., None] * np.array([1.0, 0.8, 0.5], np.float32))
    for _ in range(int(rng.integers(0, 3))):  # grade stamp on the wide face (rows 24-56)
        _stamp(img, rng, int(rng.uniform(50, w - 250)), int(rng.uniform(30, 44)))
    return np.clip(img, 0, 1).astype(np.float32)


def _stamp(img: np.ndarray, rng: np.random.Generator, x: int, y: int) -> None:
    """Draw a faint ink grade stamp (mill number, grade, species) into a wood tile."""
    ink = tuple(float(c) for c in rng.choice([[0.15, 0.18, 0.35], [0.12, 0.12, 0.12], [0.35, 0.12, 0.12]]))
    mask = np.zeros(img.shape[:2], np.uint8)
    text = str(rng.choice(["SPF S-DRY 2", "NLGA SPF No.2", "KD-HT SPF 2", "S-P-F STUD"]))
    cv2.putText(mask, text, (x, y + 8), cv2.FONT_HERSHEY_PLAIN, 0.9, 255, 1, cv2.LINE_AA)
    cv2.rectangle(mask, (x - 4, y - 6), (x + 8 * len(text) + 4, y + 12), 255, 1, cv2.LINE_AA)
    a = (mask.astype(np.float32) / 255.0 * rng.uniform(0.4, 0.75))[..., None]
    img[:] = img * (1 - a) + np.array(ink, np.float32) * a


@lru_cache(maxsize=16)
def endgrain(variant: int) -> np.ndarray:
    """End grain of a sawn board: concentric growth rings, darker and rougher."""
    rng = _rng("endgrain", variant)
    h, w = 96, 96
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    cy, cx = rng.uniform(-150, -40), rng.uniform(0, w)
    r = np.hypot(yy - cy, xx - cx) / rng.uniform(3, 5) + 0.8 * periodic_noise(rng, (h, w), 2.5)
    rings = (0.5 + 0.5 * np.sin(2 * np.pi * r)) ** 3
    base = np.array([0.70, 0.55, 0.36], np.float32)
    img = base * (1 - 0.35 * rings[..., None]) * (1 + 0.08 * periodic_noise(rng, (h, w), 0.5))[..., None]
    return np.clip(img, 0, 1).astype(np.float32)


@lru_cache(maxsize=16)
def plywood(variant: int) -> np.ndarray:
    """Four 2.44 x 1.22 m plywood sheets (2 x 2) with face veneer, patches and screw heads."""
    rng = _rng("plywood", variant)
    sw, sh = 488, 244  # one sheet at 5 mm per texel
    h, w = 2 * sh, 2 * sw
    warp = periodic_noise(rng, (h, w), beta=3.5)
    fine = periodic_noise(rng, (h, w), beta=1.2)
    yy = np.arange(h, dtype=np.float32)[:, None]
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (yy / rng.uniform(7, 14) + 2.5 * warp))
    base = np.array([0.78, 0.64, 0.46], np.float32) * rng.uniform(0.85, 1.05)
    img = base * (1 - 0.12 * grain[..., None]) * (1 + 0.04 * fine[..., None])
    for i in range(2):
        for j in range(2):
            img[i * sh:(i + 1) * sh, j * sw:(j + 1) * sw] *= rng.uniform(0.9, 1.08, 3).astype(np.float32) ** 0.3
    dirt = np.clip(periodic_noise(rng, (h, w), beta=3.0), 0, None)[..., None]
    img *= 1 - 0.10 * dirt
    for _ in range(int(rng.integers(15, 40))):  # patches, pencil marks, glue stains
        p = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        if rng.random() < 0.5:
            cv2.ellipse(img, p, (int(rng.uniform(4, 12)), int(rng.uniform(2, 5))), 0, 0, 360,
                        tuple(float(c) for c in base * 0.8), -1, cv2.LINE_AA)
        else:
            q = (p[0] + int(rng.uniform(-60, 60)), p[1] + int(rng.uniform(-8, 8)))
            cv2.line(img, p, q, (0.35, 0.33, 0.32), 1, cv2.LINE_AA)
    img[:, ::sw] *= 0.45  # sheet joints
    img[::sh, :] *= 0.45
    for x in range(12, w, 61):
        for y in (6, sh - 6, sh + 6, h - 6):
            cv2.circle(img, (x, y), 1, (0.35, 0.33, 0.30), -1)
    return np.clip(img, 0, 1).astype(np.float32)


@lru_cache(maxsize=8)
def steel(variant: int) -> np.ndarray:
    """A grey steel table top: brushing streaks, scratches, rust and oil stains."""
    rng = _rng("steel", variant)
    h, w = 512, 1024
    brush = cv2.resize(rng.standard_normal((h, 16)).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    blot = periodic_noise(rng, (h, w), beta=3.0)
    g = rng.uniform(0.45, 0.62)
    img = np.full((h, w, 3), g, np.float32) * (1 + 0.03 * brush + 0.06 * blot)[..., None]
    img *= np.array([1.0, 1.0, 1.03], np.float32)
    scratches = np.zeros((h, w), np.float32)
    for _ in range(int(rng.integers(25, 70))):
        p = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        q = p + rng.normal(0, 25, 2)
        cv2.line(scratches, tuple(map(int, p)), tuple(map(int, q)), float(rng.uniform(0.05, 0.15)), 1, cv2.LINE_AA)
    img *= (1 + scratches)[..., None]
    rust = np.clip(periodic_noise(rng, (h, w), beta=2.6) - 2.0, 0, None)[..., None] * 0.6
    img = img * (1 - 0.5 * rust) + np.array([0.40, 0.27, 0.16], np.float32) * 0.5 * rust
    return np.clip(img, 0, 1).astype(np.float32)


@lru_cache(maxsize=8)
def concrete(variant: int) -> np.ndarray:
    """A 10 x 10 m concrete floor: mottling, stains, saw-cut joints, cracks."""
    rng = _rng("concrete", variant)
    h = w = 1024
    mott = periodic_noise(rng, (h, w), beta=2.4)
    grit = periodic_noise(rng, (h, w), beta=0.3)
    g = rng.uniform(0.48, 0.62)
    tint = np.array([1.0, 0.99, 0.96], np.float32) * rng.uniform(0.97, 1.03, 3).astype(np.float32)
    img = (g * (1 + 0.07 * mott + 0.05 * grit))[..., None] * tint
    stains = np.clip(periodic_noise(rng, (h, w), beta=3.2) - 1.0, 0, None)
    img *= (1 - 0.22 * stains)[..., None]
    for _ in range(int(rng.integers(3, 9))):  # oil / water stains
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        r = int(rng.uniform(10, 60))
        spot: np.ndarray = np.zeros((h, w), np.float32)
        cv2.circle(spot, c, r, 1.0, -1)
        spot = cv2.GaussianBlur(spot, (0, 0), r / 3)
        img *= (1 - 0.25 * spot)[..., None]
    step = int(rng.uniform(300, 420))
    off = int(rng.integers(0, step))
    for x in range(off % step, w, step):
        img[:, max(x - 1, 0):x + 1] *= 0.55
    for y in range((off * 3) % step, h, step):
        img[max(y - 1, 0):y + 1, :] *= 0.55
    for _ in range(int(rng.integers(1, 4))):  # hairline cracks
        p = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        for _ in range(20):
            q = p + rng.normal(0, 12, 2)
            cv2.line(img, tuple(map(int, p)), tuple(map(int, q)), (g * 0.6,) * 3, 1, cv2.LINE_AA)
            p = q
    return np.clip(img, 0, 1).astype(np.float32)


@lru_cache(maxsize=8)
def tarp(variant: int) -> np.ndarray:
    """A tarp's shading (grey, tinted per scene): folds and creases as relief, weave, grommets."""
    rng = _rng("tarp", variant)
    h = w = 1024
    relief = 0.7 * periodic_noise(rng, (h, w), beta=3.6)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for _ in range(int(rng.integers(5, 12))):  # long fold ridges
        ang = rng.uniform(0, np.pi)
        d = (xx - rng.uniform(0, w)) * np.cos(ang) + (yy - rng.uniform(0, h)) * np.sin(ang)
        relief += rng.uniform(0.4, 1.2) * np.exp(-(d / rng.uniform(4, 15)) ** 2)
    gy, gx = np.gradient(relief)
    shade = 1.0 + 6.0 * (0.6 * gx - 0.8 * gy)
    weave = 1 + 0.03 * periodic_noise(rng, (h, w), beta=0.0)
    dirt = 1 - 0.12 * np.clip(periodic_noise(rng, (h, w), beta=2.8) - 0.8, 0, None)
    img = np.clip(shade * weave * dirt, 0.4, 1.5)
    return np.repeat(img[..., None], 3, axis=2).astype(np.float32)


@lru_cache(maxsize=4)
def paint(variant: int) -> np.ndarray:
    """Mostly flat multiplier with light mottling, for painted / plastic / fabric objects."""
    rng = _rng("paint", variant)
    img = 1 + 0.06 * periodic_noise(rng, (256, 256), beta=2.0) + 0.03 * periodic_noise(rng, (256, 256), 0.0)
    return np.repeat(img[..., None], 3, axis=2).astype(np.float32)


@lru_cache(maxsize=64)
def marker(dictionary_id: int, marker_id: int) -> np.ndarray:
    """An ArUco marker with a one-cell white quiet zone, as an RGB tile (cells x 12 texels)."""
    d = cv2.aruco.getPredefinedDictionary(dictionary_id)
    cells = d.markerSize + 2
    px = cells * 12
    img = cv2.aruco.generateImageMarker(d, marker_id, px, borderBits=1)
    pad = 12
    img = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    rgb = np.repeat((img.astype(np.float32) / 255.0)[..., None], 3, axis=2)
    return rgb * 0.88 + 0.04  # printed paper: neither pure black nor pure white


def marker_cells(dictionary_id: int) -> int:
    """Cells across a marker including its black border (no quiet zone)."""
    return int(cv2.aruco.getPredefinedDictionary(dictionary_id).markerSize + 2)
