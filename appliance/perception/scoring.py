"""Rectangle recall and precision against the visible footprints of installed members.

Criterion (documented in docs/perception.md): a rectangle R *matches* member M when
  * R lies mostly on M: area(R & M) >= ``on_member`` x area(R) (default 0.7), and
  * R covers most of M's visible part: area(R & M) >= ``covers`` x visible(M) x area(M)
    (default 0.6; visible(M) is the renderer's visible share of M's top face).
Matching is one-to-one (greedy, largest overlap first): a second rectangle on the same
member is a false positive. Recall = matched members / installed members with
visible >= 0.5; precision = matched rectangles / all rectangles, where a rectangle matched to
an installed member that is less than half visible still counts as correct.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from appliance.design.model import Design
from appliance.perception.model import Perception
from appliance.perception.refinement import intersection, polygon_area


@dataclass
class Score:
    """Counts for one frame (or a sum of frames)."""

    hit: int = 0
    want: int = 0
    good: int = 0
    total: int = 0

    def __add__(self, other: Score) -> Score:
        return Score(self.hit + other.hit, self.want + other.want, self.good + other.good,
                     self.total + other.total)

    @property
    def recall(self) -> float:
        """Share of visible installed members matched (1.0 when there are none)."""
        return self.hit / self.want if self.want else 1.0

    @property
    def precision(self) -> float:
        """Share of rectangles matched to an installed member (1.0 when there are none)."""
        return self.good / self.total if self.total else 1.0


def score_frame(design: Design, perception: Perception, truth: dict, on_member: float = 0.7,
                covers: float = 0.6, min_visible: float = 0.5) -> tuple[Score, dict]:
    """Score one frame; the details name the missed members and the unmatched rectangles."""
    installed = set(truth["installed"])
    visible = truth.get("visible", {})
    placed = truth.get("placement") or {}  # where the simulator really laid each member
    polys = {c.component_id: np.asarray((placed.get(c.component_id) or {}).get(
        "corners", c.geometry.corners), float) for c in design.components}
    rects = [(r.id, np.asarray(r.corners, float)) for r in perception.rectangles]
    wanted = {cid for cid in installed if float(visible.get(cid, 1.0)) >= min_visible}
    pairs = []
    for cid in installed:
        area_m = polygon_area(polys[cid])
        vis = float(visible.get(cid, 1.0))
        for rid, r in rects:
            inter = intersection(r, polys[cid])[0]
            if inter >= on_member * polygon_area(r) and inter >= covers * vis * area_m and inter > 0:
                pairs.append((cid in wanted, inter, cid, rid))
    # A hidden layer under a visible one (a header's lower ply) shares its rectangle: the
    # visible member takes it first, whatever the overlaps.
    pairs.sort(reverse=True)
    used_m: dict[str, str] = {}
    used_r: set[str] = set()
    for _, _, cid, rid in pairs:
        if cid in used_m or rid in used_r:
            continue
        used_m[cid] = rid
        used_r.add(rid)
    want = sorted(wanted)
    hit = sum(cid in used_m for cid in want)
    details = {"missed": sorted(c for c in want if c not in used_m),
               "false": [rid for rid, _ in rects if rid not in used_r]}
    return Score(hit, len(want), len(used_r), len(rects)), details
