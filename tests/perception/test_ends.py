"""A member's shift along its length from where its whole extent fits both ends."""

from __future__ import annotations

import numpy as np

from appliance.perception.ends import Seen, along_fit
from appliance.perception.geometry import DesignRaster

RASTER = DesignRaster(x0=-30.0, y1=10.0, px_per_inch=4.0, width=4 * 60, height=4 * 20)
HALF, WIDTH = 20.0, 1.5  # a 40 in board along x at y = 0, centred on x = 0


def _seen(board: list[tuple[float, float, float, float]], unknown=()) -> Seen:
    """Boards at the level (x0, x1, y0, y1 inches); everything else seen empty except the
    ``unknown`` boxes (no depth)."""
    xs = RASTER.x0 + (np.arange(RASTER.width) + 0.5) / RASTER.px_per_inch
    ys = RASTER.y1 - (np.arange(RASTER.height) + 0.5) / RASTER.px_per_inch
    gx, gy = np.meshgrid(xs, ys)
    level = np.zeros(gx.shape, bool)
    for x0, x1, y0, y1 in board:
        level |= (gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1)
    known = np.ones(gx.shape, bool)
    for x0, x1, y0, y1 in unknown:
        known &= ~((gx >= x0) & (gx < x1) & (gy >= y0) & (gy < y1))
    return Seen(RASTER, (level & known).ravel(), (~level & known).ravel(),
                np.zeros(gx.shape, bool), (0, RASTER.height, 0, RASTER.width))


def _fit(seen: Seen) -> tuple[float, float, float]:
    return along_fit(seen, np.zeros(2), np.array([1.0, 0.0]), np.array([0.0, 1.0]), HALF,
                     WIDTH, 0.0, 0.0, 5.0, 0.25)


def test_a_board_on_its_mark_stays_and_a_slid_one_is_measured():
    s, gain, _ = _fit(_seen([(-HALF, HALF, -0.75, 0.75)]))
    assert s == 0.0 and gain == 0.0
    s, gain, left = _fit(_seen([(-HALF + 2.5, HALF + 2.5, -0.75, 0.75)]))
    assert abs(s - 2.5) <= 0.25 and gain >= 4.0 and left >= 2.0


def test_the_end_running_into_missing_depth_is_measured_from_the_other_end():
    # slid 2.5 in towards -x, where the depth has no data (the stereo band at the border)
    s, gain, left = _fit(_seen([(-HALF - 2.5, HALF - 2.5, -0.75, 0.75)],
                               unknown=[(-HALF - 6, -HALF + 0.25, -3, 3)]))
    assert abs(s + 2.5) <= 0.25 and gain >= 2.0 and left >= 2.0


def test_a_board_in_line_past_an_end_leaves_no_end_of_the_mark_empty():
    # on its mark (one sample line off its narrower top: empty along its whole length;
    # its far end without depth), an offcut lying in line a little past its near end: the
    # evidence alone would slide it, but no stretch of its mark is seen empty
    seen = _seen([(-HALF, HALF, -0.75, 0.5), (HALF + 1.0, HALF + 6.0, -0.75, 0.75)],
                 unknown=[(-HALF - 0.5, -HALF + 5.0, -0.75, 0.5)])
    s, gain, left = _fit(seen)
    assert s > 2.0 and gain >= 1.5
    assert left < 0.2 * abs(s), (s, gain, left)
