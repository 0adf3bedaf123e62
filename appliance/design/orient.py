"""A wall drawn rotated, sideways, upside down or mirrored, brought into the design frame.

The design frame has the studs vertical and the bottom plate at the bottom. Studs are the
most common direction among members that span most of the wall (blocking rows are short);
which end is the top is told by the top plates (doubled), the headers above mid-height
and a raked gable.
"""

from __future__ import annotations

import numpy as np

from appliance.design.members import Member


def _residual(angle: float) -> float:
    """Angle modulo 90 degrees, in (-45, 45]."""
    r = angle % 90.0
    return r - 90.0 if r > 45.0 else r


def _rotation(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def dominant_tilt(members: list[Member]) -> float:
    """The grid angle most members follow (degrees, (-45, 45])."""
    res = np.array([_residual(m.angle) for m in members])
    bins = np.round(res * 2) / 2
    values, counts = np.unique(bins, return_counts=True)
    mode = float(values[counts.argmax()])
    near = res[np.abs(res - mode) <= 0.75]
    return float(near.mean()) if near.size else mode


def _top_score(members: list[Member], lin: np.ndarray) -> float:
    """> 0 when the drawing's +y end looks like the top of the wall, < 0 the bottom."""
    pts = [m.corners @ lin.T for m in members]
    allp = np.concatenate(pts)
    (x0, y0), (x1, y1) = allp.min(axis=0), allp.max(axis=0)
    width, mid = x1 - x0, (y0 + y1) / 2
    score = 0.0
    for m, p in zip(members, pts, strict=True):
        d = lin @ m.d
        horizontal = abs(d[1]) < 0.035
        lo, hi = p[:, 1].min(), p[:, 1].max()
        if horizontal and m.length >= 0.8 * width:
            near_top, near_bottom = hi >= y1 - 3.2, lo <= y0 + 3.2
            score += float(near_top) - float(near_bottom)  # a doubled top plate
        elif horizontal and m.width > 1.5 + 0.05:
            score += 0.5 if (lo + hi) / 2 > mid else -0.5  # headers sit above mid-height
        elif not horizontal and abs(d[0]) > 0.2 and (lo > mid or hi < mid):
            score += 1.0 if lo > mid else -1.0  # a raked gable top plate
    return score


def normalise(members: list[Member], mirrored: bool) -> tuple[np.ndarray, str, bool]:
    """(2x2 linear map into the design frame, what was done, mirrored) for the members.

    ``mirrored`` says the whole wall came through one mirroring block reference: an upside-
    down result is then undone by a mirror (restoring the block), else by a half turn.
    """
    tilt = dominant_tilt(members)
    lin = _rotation(-tilt)
    dirs = np.array([lin @ m.d for m in members])
    pts = np.concatenate([m.corners for m in members]) @ lin.T
    extent = pts.max(axis=0) - pts.min(axis=0)
    lengths = np.array([m.length for m in members])
    # studs: many members spanning most of the wall's height (blocking rows are short)
    vertical = int(np.sum((np.abs(dirs[:, 0]) < 0.035) & (lengths >= 0.5 * extent[1])))
    horizontal = int(np.sum((np.abs(dirs[:, 1]) < 0.035) & (lengths >= 0.5 * extent[0])))
    turn = 0.0
    if horizontal > vertical:
        turn = 90.0
        lin = _rotation(90.0) @ lin
    flipped = False
    if _top_score(members, lin) < 0:
        if mirrored:
            lin = np.diag([1.0, -1.0]) @ lin
            flipped = True
        else:
            lin = _rotation(180.0) @ lin
            turn += 180.0
    total = (turn - tilt + 180.0) % 360.0 - 180.0  # the turn applied, (-180, 180]
    turned = abs(total) > 1e-6
    if flipped:
        what = "drawn upside down in a mirrored block reference: mirrored back" + (
            f" and turned {total:+.2f} deg" if turned else "")
    elif turned:
        what = f"drawn rotated by {-total:+.2f} deg: turned {total:+.2f} deg into the design frame"
    else:
        what = ""
    return lin, what, flipped
