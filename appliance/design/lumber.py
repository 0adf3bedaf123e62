"""Lumber sizes: '2x4', '2X6', '38x140' -> actual dimensions, found in drawing text.

Nominal imperial sizes map to their dressed dimensions (2x4 is 1.5 x 3.5 in); a metric
size is its actual dimensions in millimetres (38x89 is 1.496 x 3.504 in).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from appliance.errors import BadInputError

NOMINAL_DEPTHS = {2: 1.5, 3: 2.5, 4: 3.5, 6: 5.5, 8: 7.25, 10: 9.25, 12: 11.25}
WALL_DEPTH_RANGE_IN = (2.4, 7.3)  # 2x3 .. 2x8: what a framed wall can be made of
SIZE_PATTERN = r"^(2x(3|4|6|8|10|12)|[1-9]\d(\.\d)?x[1-9]\d{1,2}(\.\d)?)$"
_MENTION = re.compile(r"(?<![\d.])(\d{1,2}(?:\.\d)?)\s*[xX\u00d7]\s*(\d{1,3}(?:\.\d)?)(?![\d.])")
_CALLOUT = re.compile(r"\(\s*\d\s*\)\s*$|\b\d\s*-\s*$")  # "(2) 2x10", "2-2x10": a built-up callout
_MEMBER_WORDS = re.compile(r"^\s*(HDR|HEADER|BEAM|LINTEL|GIRDER|SILL|BLK|BLOCKING)\b", re.IGNORECASE)


@dataclass(frozen=True)
class Lumber:
    """One lumber size: its name as written (normalised) and actual dimensions in inches."""

    name: str
    thickness_in: float
    depth_in: float


def parse_size(text: str, source: str = "--lumber") -> Lumber:
    """'2x4', '2X6', '38x89' -> Lumber; anything else is a BadInputError naming the source."""
    found = size_of(text.strip())
    if found is None:
        raise BadInputError(source, f"not a lumber size: {text!r} (use 2x4, 2x6, ... or "
                                    "metric millimetres such as 38x89)")
    return found


def size_of(text: str) -> Lumber | None:
    """The lumber a single size token names, or None."""
    m = _MENTION.fullmatch(text.strip())
    if m is None:
        return None
    a, b = float(m.group(1)), float(m.group(2))
    if a == 2 and b in NOMINAL_DEPTHS:
        return Lumber(f"2x{int(b)}", 1.5, NOMINAL_DEPTHS[int(b)])
    if 15 <= a <= 100 and 30 <= b <= 400 and b >= a:
        name = f"{m.group(1)}x{m.group(2)}"
        return Lumber(name, round(a / 25.4, 4), round(b / 25.4, 4))
    return None


def mentions(text: str) -> list[tuple[Lumber, bool]]:
    """Every lumber size in a text, each with whether it is a member callout ('(2) 2x10 HDR')
    rather than a statement about the wall ('2x4 STUDS @ 16 in O.C.')."""
    out = []
    for m in _MENTION.finditer(text):
        lumber = size_of(m.group(0))
        if lumber is None:
            continue
        callout = bool(_CALLOUT.search(text[:m.start()]) or _MEMBER_WORDS.match(text[m.end():]))
        out.append((lumber, callout))
    return out


def wall_lumber(texts: list[str]) -> tuple[Lumber, str] | None:
    """The wall lumber the notes name most often (callouts and non-wall sizes left out),
    with the text that named it; None when no note names one."""
    counts: dict[Lumber, list[str]] = {}
    for text in texts:
        for lumber, callout in mentions(text):
            lo, hi = WALL_DEPTH_RANGE_IN
            if not callout and lo <= lumber.depth_in <= hi:
                counts.setdefault(lumber, []).append(text)
    if not counts:
        return None
    best = max(counts.items(), key=lambda kv: (len(kv[1]), -kv[0].depth_in))
    return best[0], " ".join(best[1][0].split())[:60]


def nominal_for(width_in: float, wall: Lumber) -> str:
    """The size whose depth a built-up member shows in the elevation ('2x10' for 9.25 in)."""
    if wall.name.startswith("2x"):
        for n, depth in NOMINAL_DEPTHS.items():
            if abs(depth - width_in) <= 0.05:
                return f"2x{n}"
    return f"{wall.name.split('x')[0]}x{round(width_in * 25.4)}" if not wall.name.startswith(
        "2x") else f"{width_in:g} in"


def name_of(thickness_in: float, depth_in: float) -> str:
    """'2x6' for 1.5 x 5.5 in, else the metric size in millimetres ('45x145')."""
    for n, depth in NOMINAL_DEPTHS.items():
        if abs(thickness_in - 1.5) <= 0.02 and abs(depth_in - depth) <= 0.02:
            return f"2x{n}"
    return f"{round(thickness_in * 25.4)}x{round(depth_in * 25.4)}"
