"""Per-component evidence: height tolerances come from the levels a footprint can show."""

import numpy as np

from appliance.design.model import Design
from appliance.perception.evidence import component_evidence, footprint_pixels, local_levels
from appliance.perception.geometry import INCH, DesignRaster
from appliance.perception.settings import PerceptionSettings
from appliance.perception.surface import Surface
from tests.fixtures.reference_frame import provisional_design


def _with_third_header_layer() -> Design:
    """The reference design with a third stacked header layer (top 4.5 in) on the window."""
    design = provisional_design()
    layer2 = design.by_id()["window_1_header_layer_2"]
    geometry = layer2.geometry.model_copy(update={"z_range": [3.0, 4.5]})
    layer3 = layer2.model_copy(update={"component_id": "window_1_header_layer_3",
                                       "geometry": geometry})
    return design.model_copy(update={"components": [*design.components, layer3]})


def _surface(design: Design, raster: DesignRaster, stud: str, offsets_in: np.ndarray) -> Surface:
    """Every level sample at the table, except the stud's footprint: its top plus offsets."""
    levels = sorted({0.0} | {round(c.geometry.z_range[1] * INCH, 5) for c in design.components})
    shape = (raster.height, raster.width)
    top = design.by_id()[stud].geometry.z_range[1] * INCH
    idx = footprint_pixels(design, raster)[stud]
    heights = {}
    for lv in levels:
        h = np.zeros(shape, np.float32).ravel()
        h[idx] = top + np.resize(offsets_in, idx.size) * INCH
        heights[lv] = h.reshape(shape)
    at = {lv: np.zeros(shape, bool) for lv in levels}
    return Surface(levels, heights, at, heights[levels[-1]], np.ones(shape, bool))


def _at_top(design: Design, stud: str, offsets_in: np.ndarray) -> float:
    settings = PerceptionSettings()
    raster = DesignRaster.around(design.extent(), settings.margin_in, settings.px_per_inch)
    surf = _surface(design, raster, stud, offsets_in)
    lab = np.zeros((raster.height, raster.width, 3), np.float32)
    ev = {e.component_id: e for e in component_evidence(design, raster, surf, lab, settings)}
    return ev[stud].at_top


def test_levels_elsewhere_on_the_design_do_not_tighten_a_members_tolerance():
    design = _with_third_header_layer()
    settings = PerceptionSettings()
    raster = DesignRaster.around(design.extent(), settings.margin_in, settings.px_per_inch)
    levels = local_levels(design, raster)
    assert levels["stud_1"] == [0.0, round(5.5 * INCH, 5)]
    assert round(4.5 * INCH, 5) in levels["window_1_header_layer_1"]  # stacked: it can show
    # Depth noise of +-0.7 in on a stud's top (correlated noise the 5x5 median keeps): the
    # 4.5 in header level across the wall would cap the tolerance at 0.5 in otherwise.
    noise = np.linspace(-0.7, 0.7, 15)
    assert _at_top(design, "stud_1", noise) == 1.0


def test_a_stacked_layer_keeps_the_half_gap_tolerance_to_the_layer_below():
    design = provisional_design()
    # The lower header layer (1.5 in below the top layer) must not count as the top layer.
    assert _at_top(design, "window_1_header_layer_2", np.linspace(-1.5, -0.8, 7)) == 0.0
    assert _at_top(design, "window_1_header_layer_2", np.linspace(-0.7, 0.7, 7)) == 1.0
