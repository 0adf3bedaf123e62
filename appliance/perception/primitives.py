"""Geometric primitives on raster pixel coordinates (col, row): polygon coverage, the
minimum-area rectangle (Freeman & Shapira). Rectangles are (4, 2) corner arrays."""

from __future__ import annotations

import numpy as np

from appliance.perception.geometry import fill_cells


def polygon_coverage(mask: np.ndarray, corners: np.ndarray) -> float:
    """Share of the pixels inside a polygon (raster px) that are set in the mask."""

    h, w = mask.shape
    x0, y0 = np.floor(corners.min(axis=0)).astype(int)
    x1, y1 = np.ceil(corners.max(axis=0)).astype(int) + 1
    x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1c <= x0c or y1c <= y0c:
        return 0.0
    roi = np.zeros((y1c - y0c, x1c - x0c), np.uint8)
    fill_cells(roi, corners, (x0c, y0c))
    n = int(roi.sum())
    return float(mask[y0c:y1c, x0c:x1c][roi.astype(bool)].sum()) / n if n else 0.0


def min_area_rect(points: np.ndarray) -> np.ndarray:
    """The minimum-area rectangle (4, 2) around points (Freeman & Shapira)."""
    import cv2

    return cv2.boxPoints(cv2.minAreaRect(points.astype(np.float32))).astype(float)
