"""Drawing units to inches: $INSUNITS when the geometry agrees, else the lumber thickness.

The paper recovers scale by mapping the nominal lumber thickness (1.5 in) to the shortest
member edge; here the candidate thickness is the separation of parallel, overlapping line
pairs that best explains all pairs as standard lumber dimensions.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from appliance.design.segments import Line

log = logging.getLogger(__name__)

THICKNESS_IN = 1.5
# $INSUNITS code -> inches per drawing unit
INSUNITS_TO_INCH = {1: 1.0, 2: 12.0, 3: 63360.0, 4: 1 / 25.4, 5: 1 / 2.54, 6: 1 / 0.0254,
                    7: 1 / 0.0000254, 8: 1e-6, 9: 1e-3, 10: 36.0, 14: 1 / 0.254}
UNIT_NAMES = {1: "inches", 2: "feet", 3: "miles", 4: "millimetres", 5: "centimetres",
              6: "metres", 7: "kilometres", 8: "microinches", 9: "mils", 10: "yards",
              14: "decimetres"}


@dataclass
class ScaleDecision:
    """Inches per drawing unit and the reason, for the import log and the SCM."""

    inches_per_unit: float
    source: str  # "insunits" or "lumber_thickness"
    note: str


def pair_separations(lines: list[Line], neighbours: int = 8) -> np.ndarray:
    """Separations to the nearest parallel line that overlaps over at least 3x the distance."""
    seps: list[float] = []
    by_group: dict[int, list[Line]] = {}
    for line in lines:
        by_group.setdefault(line.group, []).append(line)
    for group in by_group.values():
        group.sort(key=lambda ln: ln.offset)
        for i, a in enumerate(group):
            for b in group[i + 1: i + 1 + neighbours]:
                sep = b.offset - a.offset
                if sep <= 0:
                    continue
                overlap = min(a.u1, b.u1) - max(a.u0, b.u0)
                if overlap >= 3 * sep:
                    seps.append(sep)
                    break
    return np.array(seps)


def score(seps: np.ndarray, inches_per_unit: float, dims: tuple[float, ...], tol: float) -> int:
    """How many separations become standard lumber dimensions at this scale."""
    if len(seps) == 0:
        return 0
    s = seps * inches_per_unit
    return int(np.sum(np.min(np.abs(s[:, None] - np.array(dims)[None, :]), axis=1) <= tol))


def _clusters(values: np.ndarray, rel: float = 0.005) -> list[tuple[float, int]]:
    out: list[tuple[float, int]] = []
    for v in np.sort(values):
        if out and v - out[-1][0] <= rel * out[-1][0]:
            c, n = out[-1]
            out[-1] = ((c * n + v) / (n + 1), n + 1)
        else:
            out.append((float(v), 1))
    return out


def decide_scale(lines: list[Line], insunits: int, dims: tuple[float, ...], tol: float,
                 source: str) -> ScaleDecision | None:
    """Choose inches per drawing unit; None when no lumber-like pairs exist at all."""
    seps = pair_separations(lines)
    if len(seps) == 0:
        return None
    clusters = _clusters(seps)
    repeated = [c for c in clusters if c[1] >= 2] or clusters
    candidates = [c for c, _ in repeated[:8]]
    scored = [(score(seps, THICKNESS_IN / c, dims, tol), -c, THICKNESS_IN / c) for c in candidates]
    best_score, _, best_scale = max(scored)
    header = INSUNITS_TO_INCH.get(insunits)
    name = UNIT_NAMES.get(insunits, f"code {insunits}")
    if header is not None:
        header_score = score(seps, header, dims, tol)
        if header_score > 0 and header_score >= 0.8 * best_score:
            note = (f"units from $INSUNITS={insunits} ({name}); consistent with the 1.5 in "
                    f"lumber thickness ({header_score} lumber-sized edge pairs)")
            log.info("%s: %s", source, note)
            return ScaleDecision(header, "insunits", note)
    for code, factor in INSUNITS_TO_INCH.items():  # snap to a standard unit when within 1 %
        if abs(best_scale / factor - 1) < 0.01:
            best_scale = factor
            unit = UNIT_NAMES[code]
            break
    else:
        unit = f"{best_scale:.6g} in per drawing unit"
    why = ("$INSUNITS is not set" if insunits == 0 or header is None and insunits == 0 else
           f"$INSUNITS={insunits} ({name}) contradicts the geometry" if header is not None else
           f"$INSUNITS={insunits} is not a length unit")
    note = (f"{why}; scale from the nominal lumber thickness (shortest member edge = 1.5 in): "
            f"drawing units are {unit} ({best_score} lumber-sized edge pairs)")
    log.info("%s: %s", source, note)
    return ScaleDecision(best_scale, "lumber_thickness", note)
