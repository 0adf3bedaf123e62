"""The registration's data: how a member lies, its search window, the search's parameters.

Kept apart from :mod:`appliance.perception.registration` so that the claims between members
(:mod:`.claims`) and neighbours' lays (:mod:`.lay`), which the registration calls, can name
its types and the :class:`Registrar` they work through without importing it back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from appliance.perception.geometry import DesignRaster


@dataclass(frozen=True)
class Placement:
    """How one member lies relative to its footprint (design inches and degrees)."""

    component_id: str
    status: str  # on_footprint | misplaced | not_found | not_in_view
    coverage: float  # share of the best band at the member's top level
    design_coverage: float  # the same at the design pose
    offset_in: tuple[float, float]  # centre shift (design x, y)
    angle_deg: float  # turn about the footprint centre, counter-clockwise
    corners: np.ndarray  # (4, 2) the footprint as the member lies
    footprint_empty: float = 0.0  # share of its own footprint seen empty at its level

    @property
    def moved(self) -> bool:
        """Whether it lies measurably off its design footprint."""
        return self.offset_in != (0.0, 0.0) or self.angle_deg != 0.0

    def as_evidence(self) -> dict:
        """Optional keys for a component's evidence (rectangles.json, state.json)."""
        return {"placement": self.status, "placement_coverage": round(self.coverage, 3),
                "offset_in": [round(self.offset_in[0], 2), round(self.offset_in[1], 2)],
                "angle_deg": round(self.angle_deg, 2)}


@dataclass
class Window:
    """One member's search window: ROI, claimed cells, strided cell coordinates."""

    component_id: str
    level: float  # metres
    center: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    half: float  # half length, in
    width: float
    corners: np.ndarray
    roi: tuple[int, int, int, int]  # r0, r1, c0, c1 (raster rows/cols)
    claimed: np.ndarray  # bool ROI: other members' footprints
    cells: np.ndarray  # flat raster indices of strided unclaimed ROI cells
    u: np.ndarray
    v: np.ndarray
    angles: np.ndarray  # trial turns, degrees
    stride: int  # every stride-th angle is a whole-degree (coarse) trial
    vmax: float  # across-width reach of the histograms, in
    nbins: int
    all_hist: np.ndarray  # (angles, bins) counts of all strided unclaimed cells (lazy rows)
    done: np.ndarray  # which rows of all_hist are computed
    own: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # cells on its footprint
    near: list = field(default_factory=list)  # members whose footprints lie in the window
    slopes: dict = field(default_factory=dict)  # per camera pose: ray slope (u, v) per cell


@dataclass(frozen=True)
class Params:
    """Search range, tolerances and thresholds of the registration."""

    max_shift_in: float = 5.0
    max_turn_deg: float = 11.0
    max_end_turn_in: float = 12.0  # long members: search turns moving an end at most this
    turn_step_deg: float = 1.0
    along_search_in: float = 5.0
    end_margin_in: float = 0.75
    found: float = 0.5  # band coverage at which a member is found
    near_best: float = 0.03  # poses within this coverage of the best count as as good
    near_best_fine: float = 0.01  # the same among the fine turns
    tol_offset_in: float = 1.0  # a site's tolerance (PlacementSettings): beyond it, misplaced
    tol_angle_deg: float = 3.0
    misplaced_seen: float = 0.55  # band coverage a board needs to be called misplaced
    misplaced_gain: float = 0.15  # the off pose must explain this much more than the design
    min_candidate: float = 0.5  # unclaimed share a candidate band needs
    seen_floor: float = 0.9  # a band's coverage is over at least this share of its cells
    on_design: float = 0.9  # design-pose coverage above which no other pose is searched
    along_evidence_in: float = 1.5  # a shift along needs this much more band explained
    along_left: float = 0.2  # the end it leaves seen empty over this share of the slide
    min_along_in: float = 1.0  # shorter shifts along are end noise (depth edges, lumber)
    empty_drop_in: float = 1.5  # a cell is seen empty at a level where the ray sees this far below
    side_drop_in: float = 0.8  # a side face passes the level test this far below the top
    near_best_side: float = 0.03  # shifts along a side face's run within this coverage
    same_coverage: float = 0.1  # two claims this close in coverage: the nearer footprint wins
    seen_empty: float = 0.5  # share of a footprint seen empty for its mark to count as empty
    mark_taken: float = 0.25  # below this share seen empty a mark is taken (a board on it)
    conflict: float = 0.4  # two found boards overlapping this share of the smaller: one
    lay_turn_deg: float = 2.0  # a neighbour seen on its footprint is measured within a crew's
    lay_shift_in: float = 0.5  # lay (turn, sideways shift) when it may explain another's band
    lay_end_in: float = 1.0  # a long neighbour's lay turns its ends at most this


class Registrar(Protocol):
    """What claims and lays use of a :class:`appliance.perception.registration.Registration`."""

    p: Params
    raster: DesignRaster
    by_id: dict[str, Window]
    crossing: set[tuple[str, str]]
    design_corners: dict[str, np.ndarray]

    def one(self, w: Window, f: Any, ex: np.ndarray | None = None) -> Placement:
        """Register one member in one frame (``f``: its :class:`appliance.perception.lay.Frame`)."""
        ...

    def placed(self, w: Window, best: float, design_cov: float, theta: float, shift: float,
               along: float) -> Placement:
        """The placement of a member found at this pose."""
        ...
