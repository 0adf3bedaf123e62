"""Crew members seen from the ceiling: hard hat / head, shoulders, arms; leaning or walking."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from appliance.design.model import Design
from appliance.sim.render.objects import INCH, ellipsoid, frame_axes
from appliance.sim.render.raster import Prim
from appliance.sim.scene import Visitor
from appliance.workcell import Workcell

SHIRTS = [(0.85, 0.9, 0.15), (0.95, 0.45, 0.08), (0.15, 0.2, 0.35), (0.45, 0.45, 0.47),
          (0.6, 0.15, 0.12), (0.25, 0.4, 0.3), (0.85, 0.85, 0.85)]
SKIN = [(0.87, 0.68, 0.55), (0.7, 0.5, 0.38), (0.45, 0.3, 0.22), (0.3, 0.2, 0.15)]
HATS = [(0.95, 0.95, 0.93), (0.95, 0.8, 0.1), (0.95, 0.45, 0.05), (0.15, 0.35, 0.75)]


def _p(color: tuple[float, float, float], spec: float = 0.08) -> dict:
    return {"variant": 1, "offset": (0.0, 0.0), "tint": np.asarray(color, float), "spec": spec}


def _limb(a: np.ndarray, b: np.ndarray, radius: float, color: tuple[float, float, float]) -> Prim:
    """An elongated ellipsoid from point a to point b."""
    d = b - a
    ax = frame_axes(d)
    A = np.stack([ax[:, 0] * (np.linalg.norm(d) / 2 + radius * 0.5), ax[:, 1] * radius,
                  ax[:, 2] * radius], axis=1)
    return ellipsoid((a + b) / 2, A, "paint", _p(color))


def person(base: np.ndarray, facing: float, lean: float, reach: list[np.ndarray],
           rng: np.random.Generator, floor: float) -> list[Prim]:
    """A person standing at ``base`` (x, y) facing ``facing`` rad, bent forward by ``lean`` rad."""
    height = rng.uniform(1.62, 1.92)
    shirt = SHIRTS[int(rng.integers(len(SHIRTS)))]
    skin = SKIN[int(rng.integers(len(SKIN)))]
    fwd = np.array([np.cos(facing), np.sin(facing), 0.0])
    side = np.array([-fwd[1], fwd[0], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    hip = np.array([base[0], base[1], floor + 0.52 * height])
    spine = np.cos(lean) * up + np.sin(lean) * fwd
    neck = hip + spine * 0.30 * height
    prims: list[Prim] = []
    prims.append(_limb(hip - 0.05 * spine, neck, 0.17, shirt))  # torso
    sh_ax = np.stack([side * 0.23, np.cross(spine, side) * 0.11, spine * 0.09], axis=1)
    prims.append(ellipsoid(neck - 0.03 * spine, sh_ax, "paint", _p(shirt)))  # shoulders
    head = neck + spine * 0.13 + fwd * 0.03
    prims.append(ellipsoid(head, np.eye(3) * 0.095, "paint", _p(skin)))
    if rng.random() < 0.75:
        hat = np.stack([fwd * 0.15, side * 0.13, spine * 0.085], axis=1)
        prims.append(ellipsoid(head + spine * 0.05 + fwd * 0.01, hat, "paint",
                               _p(HATS[int(rng.integers(len(HATS)))], 0.5)))
    else:
        prims.append(ellipsoid(head + spine * 0.03 - fwd * 0.01, np.eye(3) * 0.092, "paint",
                               _p((0.12, 0.09, 0.07))))
    prims.append(_limb(hip - 0.1 * up, np.array([base[0], base[1], floor + 0.05]), 0.1,
                       (0.2, 0.22, 0.3)))  # legs (mostly hidden)
    for k, s in enumerate((-1.0, 1.0)):
        shoulder = neck - 0.04 * spine + s * side * 0.2
        hand = reach[k] if k < len(reach) else shoulder - up * 0.55 + fwd * 0.1
        elbow = (shoulder + hand) / 2 + s * side * 0.08 + up * 0.05
        prims.append(_limb(shoulder, elbow, 0.055, shirt))
        prims.append(_limb(elbow, hand, 0.045, skin if rng.random() < 0.5 else shirt))
        prims.append(ellipsoid(hand, np.eye(3) * 0.05, "paint", _p(skin)))
    return prims


def people(count: int, design: Design, workcell: Workcell, rng: np.random.Generator) -> list[Prim]:
    """``count`` crew members: most lean over the frame from a table edge, some walk past."""
    if count <= 0:
        return []
    t = workcell.table
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    floor = -t.height_m
    ex = design.extent()
    fx0, fy0, fx1, fy1 = (v * INCH for v in ex)
    prims: list[Prim] = []
    for _ in range(count):
        if rng.random() < 0.7:  # leaning over from a long edge, hands on the frame
            below = rng.random() < 0.5
            bx = rng.uniform(x0 + 0.3, x1 - 0.3)
            by = y0 - rng.uniform(0.15, 0.3) if below else y1 + rng.uniform(0.15, 0.3)
            facing = np.pi / 2 if below else -np.pi / 2
            facing += rng.normal(0, 0.25)
            lean = rng.uniform(0.5, 1.15)
            fwd = np.array([np.cos(facing), np.sin(facing)])
            reach = []
            for s in (-1, 1):
                hxy = np.array([bx, by]) + fwd * rng.uniform(0.45, 0.75) + s * np.array([-fwd[1], fwd[0]]) * rng.uniform(0.15, 0.35)
                hxy = np.clip(hxy, [fx0, fy0], [fx1, fy1])
                reach.append(np.array([hxy[0], hxy[1], rng.uniform(0.16, 0.3)]))
            prims += person(np.array([bx, by]), facing, lean, reach, rng, floor)
        else:  # walking past beyond an edge
            below = rng.random() < 0.5
            by = y0 - rng.uniform(0.45, 0.8) if below else y1 + rng.uniform(0.45, 0.8)
            bx = rng.uniform(x0, x1)
            facing = (0.0 if rng.random() < 0.5 else np.pi) + rng.normal(0, 0.2)
            prims += person(np.array([bx, by]), facing, rng.uniform(0.0, 0.15), [], rng, floor)
    return prims


def visitors(specs: Sequence[Visitor], workcell: Workcell, rng: np.random.Generator) -> list[Prim]:
    """Crew members at given places: standing beyond a long edge, leaning in, hands at `at_in`."""
    t = workcell.table
    y0, y1 = t.y_range
    prims: list[Prim] = []
    for v in specs:
        hx, hy = v.at_in[0] * INCH, v.at_in[1] * INCH
        south = v.side == "south"
        base = np.array([hx, y0 - 0.2 if south else y1 + 0.2])
        facing = np.pi / 2 if south else -np.pi / 2
        spread = np.array([0.15, 0.0])
        reach = [np.array([*(np.array([hx, hy]) + s * spread), v.hands_m]) for s in (-1.0, 1.0)]
        prims += person(base, facing, 0.95, reach, rng, -t.height_m)
    return prims
