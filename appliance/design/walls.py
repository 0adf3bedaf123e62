"""Parametric wall layouts (member footprints in inches) for authoring drawings.

These are what a designer would draw: the generator script, the tests and the benchmark
turn them into DXF files with :mod:`appliance.design.authoring`. The importer never uses
this module; it recovers everything from the drawing alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Point = tuple[float, float]

T = 1.5  # 2x lumber thickness, inches
BRACE_WIDTH = 3.5  # let-in 1x4, seen flat in the elevation


@dataclass
class WallMember:
    """One member outline as drawn: footprint corners (inches) and drawing hints."""

    corners: list[Point]
    role: str  # drawing hint for layer / label choice only: plate, stud, opening, brace
    label: str = ""
    plies: int = 1  # coincident outlines stacked in z (built-up header)


@dataclass
class Opening:
    """A rough opening: x range, bottom (0 for a door) and top, inches."""

    x0: float
    x1: float
    y0: float
    y1: float
    header_depth: float = 9.25
    header_plies: int = 2
    trimmers: int = 2

    @property
    def is_door(self) -> bool:
        return self.y0 <= 0.0


@dataclass
class Brace:
    """A let-in brace by the x of its centreline at the bottom and top plates."""

    x_bottom: float
    x_top: float


@dataclass
class WallSpec:
    """A framed wall: length, height, stud layout, openings, braces, optional gable."""

    length: float
    height: float
    spacing: float = 24.0
    top_plies: int = 2
    openings: list[Opening] = field(default_factory=list)
    braces: list[Brace] = field(default_factory=list)
    peak_height: float | None = None  # gable end: top plates raked up to this height
    blocking_y: float | None = None  # a row of blocking between full-height verticals
    double_ends: bool = False  # a second stud beside each end stud (corner assembly)


def rect(x0: float, y0: float, x1: float, y1: float) -> list[Point]:
    """Counter-clockwise corners of an axis-aligned rectangle."""
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _brace(xb: float, yb: float, xt: float, yt: float) -> list[Point]:
    dx, dy = xt - xb, yt - yb
    half = BRACE_WIDTH / 2 * math.hypot(dx, dy) / dy  # horizontal half-cut at the plates
    if dx >= 0:
        return [(xb - half, yb), (xb + half, yb), (xt + half, yt), (xt - half, yt)]
    return [(xb + half, yb), (xb - half, yb), (xt - half, yt), (xt + half, yt)]


def _opening_members(op: Opening, top_y: float) -> tuple[list[WallMember], tuple[float, float]]:
    """Kings, trimmers, header, sill and cripples of one opening; returns the x span used."""
    out: list[WallMember] = []
    n = op.trimmers
    left_out = op.x0 - n * T
    right_out = op.x1 + n * T
    bottom = T
    for i in range(n):  # i = 0 is the inner layer
        out.append(WallMember(rect(op.x0 - (i + 1) * T, bottom, op.x0 - i * T, op.y1), "opening", "TRIMMER"))
        out.append(WallMember(rect(op.x1 + i * T, bottom, op.x1 + (i + 1) * T, op.y1), "opening", "TRIMMER"))
    out.append(WallMember(rect(left_out - T, bottom, left_out, top_y), "opening", "KING"))
    out.append(WallMember(rect(right_out, bottom, right_out + T, top_y), "opening", "KING"))
    hy1 = op.y1 + op.header_depth
    out.append(WallMember(rect(left_out, op.y1, right_out, hy1), "header", "HEADER", op.header_plies))
    if not op.is_door:
        out.append(WallMember(rect(op.x0, op.y0 - T, op.x1, op.y0), "opening", "SILL"))
    return out, (left_out - T, right_out + T)


def _cripples(op: Opening, spacing: float, top_y: float) -> list[WallMember]:
    out = []
    hy1 = op.y1 + op.header_depth
    k = math.floor(op.x0 / spacing) + 1
    while k * spacing - T / 2 + T <= op.x1 - 0.01:
        x = k * spacing - T / 2
        if x >= op.x0 + 0.01:
            if not op.is_door:
                out.append(WallMember(rect(x, T, x + T, op.y0 - T), "opening", "CRIPPLE"))
            if hy1 < top_y - 0.01:
                out.append(WallMember(rect(x, hy1, x + T, top_y), "opening", "CRIPPLE"))
        k += 1
    return out


def build_wall(spec: WallSpec) -> list[WallMember]:
    """Every member outline of the wall, in inches, design frame (origin lower left)."""
    members: list[WallMember] = []
    top_y = spec.height - spec.top_plies * T
    doors = sorted((op for op in spec.openings if op.is_door), key=lambda o: o.x0)
    x = 0.0
    for op in doors:
        members.append(WallMember(rect(x, 0, op.x0, T), "plate", "BOTTOM PLATE"))
        x = op.x1
    members.append(WallMember(rect(x, 0, spec.length, T), "plate", "BOTTOM PLATE"))
    if spec.peak_height is None:
        for i in range(spec.top_plies):
            y0 = top_y + i * T
            members.append(WallMember(rect(0, y0, spec.length, y0 + T), "plate", "TOP PLATE"))
        stud_top = lambda _x: top_y  # noqa: E731
    else:
        members.extend(_raked_plates(spec))
        stud_top = _rake_line(spec)
    blocked: list[tuple[float, float]] = []
    for op in spec.openings:
        extra, span = _opening_members(op, top_y)
        members.extend(extra)
        members.extend(_cripples(op, spec.spacing, top_y))
        blocked.append(span)
    xs = [0.0, spec.length - T]
    k = 1
    while k * spec.spacing + T / 2 < spec.length - T:
        xs.append(k * spec.spacing - T / 2)
        k += 1
    half = spec.length / 2
    for sx in sorted(set(xs)):
        if any(a - 0.01 < sx + T and sx < b + 0.01 for a, b in blocked):
            continue
        if spec.peak_height is not None and sx < half < sx + T:
            continue
        top_l, top_r = stud_top(sx), stud_top(sx + T)
        members.append(WallMember([(sx, T), (sx + T, T), (sx + T, top_r), (sx, top_l)], "stud", "STUD"))
    if spec.double_ends:
        for sx in (T, spec.length - 2 * T):
            members.append(WallMember(rect(sx, T, sx + T, top_y), "stud", "STUD"))
    if spec.blocking_y is not None:
        members.extend(_blocking(members, spec.blocking_y, top_y))
    for br in spec.braces:
        members.append(WallMember(_brace(br.x_bottom, T, br.x_top, top_y), "brace", "BRACE"))
    return members


def _blocking(members: list[WallMember], y: float, top_y: float) -> list[WallMember]:
    """Blocks at height y between neighbouring full-height verticals (studs, king studs)."""
    xs = sorted(min(p[0] for p in m.corners) for m in members
                if m.role in {"stud", "opening"} and m.label in {"STUD", "KING"}
                and abs(min(p[1] for p in m.corners) - T) < 1e-6
                and abs(max(p[1] for p in m.corners) - top_y) < 1e-6)
    out = []
    for a, b in zip(xs[:-1], xs[1:], strict=True):
        if b - a >= 4 * T and not any(m.label == "HEADER"
                                        and min(p[0] for p in m.corners) < b
                                        and max(p[0] for p in m.corners) > a + T for m in members):
            out.append(WallMember(rect(a + T, y, b, y + T), "blocking", "BLOCKING"))
    return out


def _rake_line(spec: WallSpec):
    """Lower edge of the raked top plate: y as a function of x."""
    assert spec.peak_height is not None
    eave = spec.height
    half = spec.length / 2
    slope = (spec.peak_height - eave) / half
    drop = T * math.hypot(1, slope)  # vertical depth of a plate 1.5 thick across the slope

    def line(x: float) -> float:
        return eave - drop + slope * (x if x <= half else spec.length - x)

    return line


def _raked_plates(spec: WallSpec) -> list[WallMember]:
    line = _rake_line(spec)
    half = spec.length / 2
    assert spec.peak_height is not None
    drop = spec.height - line(0)
    left = [(0, line(0)), (half, line(half)), (half, line(half) + drop), (0, spec.height)]
    right = [(half, line(half)), (spec.length, line(spec.length)), (spec.length, spec.height),
             (half, line(half) + drop)]
    return [WallMember(left, "plate", "TOP PLATE"), WallMember(right, "plate", "TOP PLATE")]


def reference_wall() -> WallSpec:
    """"Gable Wall Framing - Frame 1": 240 x 97.125 in, 2x6 at 24 in, one window, two braces."""
    return WallSpec(
        length=240.0,
        height=97.125,
        spacing=24.0,
        openings=[Opening(104.5, 155.5, 27.0, 60.875, header_depth=9.25, header_plies=2)],
        braces=[Brace(3.0, 70.0), Brace(237.0, 170.0)],
    )


def long_wall(n_windows: int = 12) -> WallSpec:
    """A long synthetic wall (about 300 members for 12 windows) for the benchmark."""
    bay = 192.0
    openings = [Opening(i * bay + 56.5, i * bay + 135.5, 27.0, 60.875) for i in range(n_windows)]
    braces = [Brace(3.0, 44.0), Brace(n_windows * bay - 3.0, n_windows * bay - 44.0)]
    return WallSpec(length=n_windows * bay, height=97.125, spacing=16.0, openings=openings,
                    braces=braces)
