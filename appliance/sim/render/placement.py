"""Members as a crew places them before nailing: a little off their footprints, lumber a
little off its nominal width, long verticals bowed.

Boards that touch side by side (king stud + trimmer, doubled plates) are laid as one group
and share the group's shift and turn, so they never pass through each other; a lone long
vertical may bow. A test can override any member's placement (a misplaced board).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from appliance.design.model import Component, Design
from appliance.design.tolerance import PlacementTolerance
from appliance.sim.scene import MemberPlacement, PlacementSpec

BOW_TYPES = ("stud", "king_stud", "trimmer", "cripple")
BOW_MIN_LENGTH_IN = 36.0


@dataclass
class Placed:
    """Where one member really lies (design inches): its chord rectangle, width and bow."""

    component_id: str
    corners: np.ndarray  # (4, 2) inches: the design corners moved as the member lies
    axis: np.ndarray  # (2,) unit vector along the member
    bow_in: float
    offset_in: tuple[float, float]
    angle_deg: float
    width_scale: float
    half_in: float = 0.0  # half the member's length
    misplaced: bool = False  # off its mark by more than the scene's tolerance (truth)

    def judged(self, rule: PlacementTolerance) -> Placed:
        """The same placement with ``misplaced`` set by this tolerance (the product's rule)."""
        from dataclasses import replace

        return replace(self, misplaced=rule.misplaced(math.hypot(*self.offset_in),
                                                      self.angle_deg, self.half_in))

    def truth(self) -> dict[str, Any]:
        """JSON form for truth.json."""
        return {"offset_in": [round(v, 4) for v in self.offset_in],
                "angle_deg": round(self.angle_deg, 4), "width_scale": round(self.width_scale, 5),
                "bow_in": round(self.bow_in, 4), "half_length_in": round(self.half_in, 4),
                "corners": [[round(float(x), 4), round(float(y), 4)] for x, y in self.corners],
                "misplaced": self.misplaced}


def _frame(comp: Component) -> tuple[np.ndarray, np.ndarray]:
    ang = math.radians(comp.geometry.orientation_deg)
    return np.asarray(comp.geometry.center, float), np.array([math.cos(ang), math.sin(ang)])


def _groups(design: Design, tol: float = 0.1) -> list[list[Component]]:
    """Members laid together: parallel, side by side, touching along their length."""
    comps = design.components
    parent = list(range(len(comps)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    frames = [_frame(c) for c in comps]
    for i, a in enumerate(comps):
        ca, ua = frames[i]
        for j in range(i + 1, len(comps)):
            b = comps[j]
            cb, ub = frames[j]
            if abs(abs(float(ua @ ub)) - 1) > 1e-3 or a.geometry.z_range != b.geometry.z_range:
                continue
            d = cb - ca
            across = abs(float(d @ np.array([-ua[1], ua[0]])))
            along = abs(float(d @ ua))
            if (abs(across - (a.geometry.width + b.geometry.width) / 2) < tol
                    and along < (a.geometry.length + b.geometry.length) / 2 - 1.0):
                parent[find(i)] = find(j)
    out: dict[int, list[Component]] = {}
    for i, c in enumerate(comps):
        out.setdefault(find(i), []).append(c)
    return list(out.values())


def _rot(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _clipped(rng: np.random.Generator, limit: float) -> float:
    """A normal draw with sigma limit / 2, clipped to +-limit (most boards lie close)."""
    return float(np.clip(rng.normal(0.0, limit / 2), -limit, limit)) if limit > 0 else 0.0


def _draw(rng: np.random.Generator, offset_in: float, angle_deg: float, end_in: float,
          group: list[Component]) -> tuple[np.ndarray, float]:
    """A careful lay: centre shift and turn, the turn limited so no end moves beyond end_in."""
    r = abs(_clipped(rng, offset_in))
    phi = rng.uniform(0, 2 * math.pi)
    half = max(max(c.geometry.length for c in group) / 2, 1.0)
    limit = math.degrees(math.atan(end_in / half))
    turn = float(np.clip(_clipped(rng, angle_deg), -limit, limit))
    return np.array([r * math.cos(phi), r * math.sin(phi)]), turn


def _slip(design: Design, group: list[Component], centre: np.ndarray, spec: PlacementSpec,
          rng: np.random.Generator, careful: tuple[np.ndarray, float]) -> tuple[np.ndarray, float]:
    """A slip drawn uniformly over the whole range (a shift, a turn, or both), as a crew
    could lay it: not through another member's footprint (a stud between plates cannot slide
    along its length; a let-in brace it crosses by design does not count); ``careful`` when
    no such slip is found in a few draws."""
    import cv2

    own = {c.component_id for c in group}
    mine = [np.asarray(c.geometry.corners, np.float32) for c in group]
    others = [o for o in (np.asarray(c.geometry.corners, np.float32) for c in design.components
                          if c.component_id not in own)
              if not any(cv2.intersectConvexConvex(m, o)[0] > 1.0 for m in mine)]  # crossing
    half = max(max(c.geometry.length for c in group) / 2, 1.0)
    limit = min(spec.slip_angle_deg, math.degrees(math.atan(spec.slip_end_shift_in / half)))
    for _ in range(12):
        kind = int(rng.integers(3))
        r = float(rng.uniform(0, spec.slip_offset_in)) if kind != 1 else 0.0
        phi = float(rng.uniform(0, 2 * math.pi))
        turn = float(rng.uniform(-limit, limit)) if kind != 0 else 0.0
        shift = np.array([r * math.cos(phi), r * math.sin(phi)])
        R = _rot(turn)
        ok = True
        for comp in group:
            moved = (centre + (np.asarray(comp.geometry.corners, float) - centre) @ R.T
                     + shift).astype(np.float32)
            area = comp.geometry.length * comp.geometry.width
            if any(cv2.intersectConvexConvex(moved, o)[0] > min(1.5, 0.1 * area) for o in others):
                ok = False
                break
        if ok:
            return shift, turn
    return careful


def place(design: Design, spec: PlacementSpec, rng: np.random.Generator) -> dict[str, Placed]:
    """Every member's true placement (drawn for all members, so it does not depend on the
    installed set); overrides replace the draw for their members."""
    out: dict[str, Placed] = {}
    for group in _groups(design):
        centre = np.mean([_frame(c)[0] for c in group], axis=0)
        if spec.crew:
            shift, turn = _draw(rng, spec.max_offset_in, spec.max_angle_deg,
                                spec.max_end_shift_in, group)
            if spec.slip_share > 0 and float(rng.uniform()) < spec.slip_share:
                shift, turn = _slip(design, group, centre, spec, rng, (shift, turn))
        else:
            shift, turn = np.zeros(2), 0.0
        for comp in group:
            scale = 1.0 + (float(rng.uniform(-1, 1)) * spec.width_tolerance if spec.crew else 0.0)
            bow = 0.0
            if (spec.crew and len(group) == 1 and comp.type in BOW_TYPES
                    and comp.geometry.length >= BOW_MIN_LENGTH_IN):
                bow = float(rng.uniform(-1, 1)) * spec.max_bow_in
            out[comp.component_id] = _moved(comp, centre, turn, shift, scale, bow).judged(
                spec.tolerance)
    by_id = design.by_id()
    for cid, o in spec.overrides.items():
        if cid not in by_id:
            raise ValueError(f"placement override for unknown component {cid!r}")
        c = _frame(by_id[cid])[0]
        out[cid] = _moved(by_id[cid], c, o.angle_deg, np.asarray(o.offset_in, float),
                          o.width_scale, o.bow_in).judged(spec.tolerance)
    return out


def _moved(comp: Component, pivot: np.ndarray, turn: float, shift: np.ndarray, scale: float,
           bow: float) -> Placed:
    """The member's design corners widened by ``scale`` about its centre line, then turned by
    ``turn`` degrees about ``pivot`` and shifted by ``shift`` (inches)."""
    c, u = _frame(comp)
    v = np.array([-u[1], u[0]])
    corners = np.asarray(comp.geometry.corners, float)
    rel = corners - c
    across = rel @ v
    corners = c + np.outer(rel @ u, u) + np.outer(across * scale, v)
    R = _rot(turn)
    corners = pivot + (corners - pivot) @ R.T + shift
    new_c = pivot + R @ (c - pivot) + shift
    return Placed(comp.component_id, corners, R @ u, bow,
                  (float(new_c[0] - c[0]), float(new_c[1] - c[1])), float(turn), float(scale),
                  comp.geometry.length / 2)


def misplacement(rng: np.random.Generator, shift_in: tuple[float, float] = (2.0, 4.0),
                 turn_deg: tuple[float, float] = (5.0, 10.0)) -> MemberPlacement:
    """A clearly misplaced board: shifted 2-4 in, or turned 5-10 degrees, or both."""
    kind = int(rng.integers(3))
    r = float(rng.uniform(*shift_in)) if kind != 1 else 0.0
    phi = float(rng.uniform(0, 2 * math.pi))
    turn = float(rng.uniform(*turn_deg)) * float(rng.choice([-1, 1])) if kind != 0 else 0.0
    return MemberPlacement(offset_in=(r * math.cos(phi), r * math.sin(phi)), angle_deg=turn)
