"""Temporal consistency: rectangle identities stay stable from frame to frame.

A :class:`Tracker` links each new rectangle to the previous frame's rectangle it overlaps
most (IoU), keeps that id and smooths its corners; an unmatched track survives a few frames
when its place is occluded (a person over it), so ids and edges do not flicker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.perception.refinement import iou


@dataclass
class Track:
    """One rectangle identity: its number, corners (inches), age and frames unseen."""

    number: int
    corners: np.ndarray
    hits: int = 1
    missed: int = 0


def _order_like(new: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rotate the corner order of ``new`` to best match ``ref`` (so smoothing is corner-wise)."""
    best, best_d = new, np.inf
    for k in range(4):
        for cand in (np.roll(new, k, axis=0), np.roll(new[::-1], k, axis=0)):
            d = float(np.sum((cand - ref) ** 2))
            if d < best_d:
                best, best_d = cand, d
    return best


class Tracker:
    """Keeps rectangle ids (P<number>) stable across frames; numbers are reused when freed."""

    def __init__(self, min_iou: float = 0.3, keep_frames: int = 3, smoothing: float = 0.5) -> None:
        self.min_iou = min_iou
        self.keep_frames = keep_frames
        self.smoothing = smoothing
        self.tracks: list[Track] = []
        self.memory: dict = {}  # what perception carries between frames (K-means centres)

    def _free_number(self) -> int:
        used = {t.number for t in self.tracks}
        n = 0
        while n in used:
            n += 1
        return n

    def update(self, rects: list[np.ndarray], occluded: list[bool] | None = None
               ) -> list[tuple[int, np.ndarray, bool]]:
        """Match this frame's rectangles; returns (number, corners, held) per output rectangle.

        ``occluded[i]`` says whether track i's place is hidden now (kept without a detection);
        ``held`` marks a rectangle carried over from earlier frames rather than seen now.
        """
        pairs = []
        for ti, t in enumerate(self.tracks):
            for ri, r in enumerate(rects):
                v = iou(t.corners, r)
                if v >= self.min_iou:
                    pairs.append((v, ti, ri))
        pairs.sort(reverse=True)
        used_t: set[int] = set()
        used_r: set[int] = set()
        out: list[tuple[int, np.ndarray, bool]] = []
        for _, ti, ri in pairs:
            if ti in used_t or ri in used_r:
                continue
            used_t.add(ti)
            used_r.add(ri)
            t = self.tracks[ti]
            new = _order_like(np.asarray(rects[ri], float), t.corners)
            a = self.smoothing if t.hits > 1 else 1.0
            t.corners = a * new + (1 - a) * t.corners
            t.hits += 1
            t.missed = 0
            out.append((t.number, t.corners.copy(), False))
        survivors: list[Track] = []
        for ti, t in enumerate(self.tracks):
            if ti in used_t:
                survivors.append(t)
                continue
            hidden = bool(occluded[ti]) if occluded is not None and ti < len(occluded) else False
            t.missed += 1
            if hidden and t.missed <= self.keep_frames and t.hits >= 2:
                survivors.append(t)
                out.append((t.number, t.corners.copy(), True))
        self.tracks = survivors
        for ri, r in enumerate(rects):
            if ri in used_r:
                continue
            t = Track(self._free_number(), np.asarray(r, float))
            self.tracks.append(t)
            out.append((t.number, t.corners.copy(), False))
        out.sort(key=lambda item: item[0])
        return out

    def reset(self) -> None:
        """Forget every track (a new design or a recalibration)."""
        self.tracks = []
        self.memory = {}
