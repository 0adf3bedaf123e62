"""A member's shift along its length, from where its whole extent fits both its ends.

A board of known length slid along by ``s`` covers a new stretch at one end and leaves one
at the other. Along the band the board lies in (its width, turned and shifted as the
registration found it), every stretch near either design end says one of three things at
the member's top level: a board stands there, the space is seen empty (the ray through the
level goes on down to the table or a lower member), or nothing can be told (no depth, a
person or tool above, another member's footprint with a board at the level, out of view).
The shift is the one whose extent explains the most: board inside it, empty outside it.
Unknown stretches count for neither, so an end that runs into the stereo band without
depth or onto the next member is still measured from the end that shows the table, and a
board whose ends both show what they should stays where it is. A slid board always leaves
part of its own mark: that end must be seen empty (a board seen past an end alone may be
an offcut or a neighbour lying in line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from appliance.perception.geometry import DesignRaster

STEP_IN = 0.25
LINES = (-0.375, -0.125, 0.125, 0.375)  # sample lines across the band, share of its width
INNER = 12  # bins of board beyond a stretch left that say a line lies on the board


@dataclass(frozen=True)
class Seen:
    """What the member's level shows: flat raster bools and the member's window."""

    raster: DesignRaster
    level: np.ndarray  # a surface stands at the member's top level
    empty: np.ndarray  # the space at the level is seen empty
    claimed: np.ndarray  # bool over ``roi``: other members' footprints
    roi: tuple[int, int, int, int]


def _end_profile(seen: Seen, centre: np.ndarray, a2: np.ndarray, n2: np.ndarray,
                 at_u: float, offsets: np.ndarray,
                 vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per offset bin past one end (u = at_u + offset) and sample line: seen board, seen
    empty (0/1). A board at the level on another member's footprint may be that member:
    unknown, as are cells outside the window."""
    r = seen.raster
    uu = np.broadcast_to(at_u + offsets[:, None], (len(offsets), len(vs)))
    vv = np.broadcast_to(vs[None, :], uu.shape)
    pts = centre + uu.reshape(-1, 1) * a2 + vv.reshape(-1, 1) * n2
    px = np.floor(r.to_px(pts)).astype(int)
    r0, r1, c0, c1 = seen.roi
    ok = (px[:, 0] >= c0) & (px[:, 0] < c1) & (px[:, 1] >= r0) & (px[:, 1] < r1)
    col, row = np.where(ok, px[:, 0], c0), np.where(ok, px[:, 1], r0)
    idx = row * r.width + col
    board = ok & seen.level[idx] & ~seen.claimed[row - r0, col - c0]
    empty = ok & seen.empty[idx]
    return board.reshape(uu.shape).astype(np.float32), empty.reshape(uu.shape).astype(np.float32)


def _left(inward: tuple[np.ndarray, np.ndarray], k: int) -> np.ndarray:
    """For a slide of 1..k bins away from this end: the band seen empty over the stretch
    left (in), counted on the lines that show the board itself on the INNER bins beyond
    that stretch (a line off the board shows empty all along; that is no end)."""
    board, empty = inward
    out = np.zeros(k)
    for j in range(1, k + 1):
        on = board[j:j + INNER].mean(axis=0)  # per line: the board beyond the stretch
        out[j - 1] = float((empty[:j].sum(axis=0) * on).sum()) / board.shape[1] * STEP_IN
    return out


def along_fit(seen: Seen, centre: np.ndarray, axis: np.ndarray, normal: np.ndarray,
              half: float, width: float, theta: float, shift: float, reach: float,
              near: float) -> tuple[float, float, float]:
    """(shift along the member, in; the evidence it gains over no shift, in of band; how
    much of the end it leaves is seen empty, in of band) for the member turned ``theta``
    and shifted ``shift`` across. Of the shifts within ``near`` inches of evidence of the
    best, the smallest is taken."""
    t = math.radians(theta)
    a2 = math.cos(t) * axis + math.sin(t) * normal
    n2 = -math.sin(t) * axis + math.cos(t) * normal
    k = int(round(reach / STEP_IN))
    offsets = (np.arange(k) + 0.5) * STEP_IN  # bins just past an end, outwards
    vs = np.asarray(LINES) * width + shift
    deep = (np.arange(k + INNER) + 0.5) * STEP_IN  # inward: the end left and the board beyond
    lo_out = _end_profile(seen, centre, a2, n2, -half, -offsets, vs)
    lo_in = _end_profile(seen, centre, a2, n2, -half, deep, vs)
    hi_out = _end_profile(seen, centre, a2, n2, half, offsets, vs)
    hi_in = _end_profile(seen, centre, a2, n2, half, -deep, vs)

    def net(p: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        return (p[0][:k] - p[1][:k]).mean(axis=1)

    # slid forward by s: [half, half + s] is entered, [-half, -half + s] is left
    fwd = np.cumsum(net(hi_out) - net(lo_in)) * STEP_IN
    back = np.cumsum(net(lo_out) - net(hi_in)) * STEP_IN
    gains = np.concatenate([back[::-1], [0.0], fwd])
    left = np.concatenate([_left(hi_in, k)[::-1], [0.0], _left(lo_in, k)])
    shifts = np.concatenate([-(np.arange(k, 0, -1)) * STEP_IN, [0.0], np.arange(1, k + 1) * STEP_IN])
    ok = gains >= float(gains.max()) - near
    j = int(np.argmin(np.where(ok, np.abs(shifts), np.inf)))
    return float(shifts[j]), float(gains[j]), float(left[j])
