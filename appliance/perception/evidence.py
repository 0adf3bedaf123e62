"""Design-driven evidence: what depth and colour say inside each component's own footprint.

Because camera and design are registered, every design component has a footprint in the
design raster. Its *exclusive* part (where no other, differently shaped member lies) is
measured: the share of pixels at the component's expected top height, at table height,
occluded (nearer the camera than its top), without depth, and lumber-coloured.
"""

from __future__ import annotations

import numpy as np

from appliance.design.model import Design
from appliance.perception.geometry import INCH, DesignRaster, fill_cells
from appliance.perception.model import ComponentEvidence
from appliance.perception.registration import Placement, Registration, placed_pixels
from appliance.perception.segmentation import lumber_like
from appliance.perception.settings import PerceptionSettings
from appliance.perception.surface import Surface, level_tolerance

_INDEX_CACHE: dict[tuple, dict[str, np.ndarray]] = {}
_LEVEL_CACHE: dict[tuple, dict[str, list[float]]] = {}


def _fill(poly_px: np.ndarray, raster: DesignRaster, erode_px: int = 0) -> np.ndarray:
    import cv2

    m: np.ndarray = np.zeros((raster.height, raster.width), np.uint8)
    fill_cells(m, poly_px)
    if erode_px > 0:
        eroded = cv2.erode(m, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
        if eroded.sum() >= 0.3 * m.sum():
            m = eroded
    return m.astype(bool)


def interior_mask(poly_px: np.ndarray, raster: DesignRaster) -> np.ndarray:
    """A footprint's cells less two all round (fillPoly takes a cell more on the right and
    bottom): footprints that merely touch (boards side by side, a trimmer under a header)
    share none, stacked layers and crossing members still do."""
    import cv2

    m: np.ndarray = np.zeros((raster.height, raster.width), np.uint8)
    fill_cells(m, poly_px)
    eroded = cv2.erode(m, np.ones((5, 5), np.uint8))
    return (eroded if eroded.any() else m).astype(bool)


def footprint_pixels(design: Design, raster: DesignRaster) -> dict[str, np.ndarray]:
    """Flat raster indices of each component's exclusive footprint (cached per design/raster)."""
    key = (id(design), tuple(design.ids()), raster)
    hit = _INDEX_CACHE.get(key)
    if hit is not None:
        return hit
    erode = max(int(round(0.2 * raster.px_per_inch)), 0)
    masks = {c.component_id: _fill(raster.to_px(np.asarray(c.geometry.corners)), raster, erode)
             for c in design.components}
    out: dict[str, np.ndarray] = {}
    for cid, m in masks.items():
        others = np.zeros_like(m)
        area = m.sum()
        for oid, om in masks.items():
            if oid == cid:
                continue
            inter = (m & om).sum()
            if inter and inter < 0.9 * max(area, om.sum()):  # a different member crosses it
                others |= om
        exclusive = m & ~others
        out[cid] = np.flatnonzero(exclusive if exclusive.sum() >= 0.2 * area else m)
    if len(_INDEX_CACHE) > 8:
        _INDEX_CACHE.clear()
    _INDEX_CACHE[key] = out
    return out


def local_levels(design: Design, raster: DesignRaster) -> dict[str, list[float]]:
    """Per component, the levels its footprint can show: the table and the tops of members
    whose footprints overlap it (itself included), in metres, ascending.

    A level elsewhere on the design (a third header layer across the wall) cannot be seen
    inside this footprint, so it must not tighten this member's height tolerance; nor can
    the top of a member that only touches it along an edge (a 3.0 in header ply beside the
    3.5 in king studs of a 2x4 wall): only footprints whose interiors overlap (stacked
    layers, a crossing brace) count.
    """
    key = (id(design), tuple(design.ids()), raster)
    hit = _LEVEL_CACHE.get(key)
    if hit is not None:
        return hit
    masks = {c.component_id: interior_mask(raster.to_px(np.asarray(c.geometry.corners)), raster)
             for c in design.components}
    tops = {c.component_id: round(c.geometry.z_range[1] * INCH, 5) for c in design.components}
    out = {cid: sorted({0.0} | {tops[oid] for oid, om in masks.items() if (m & om).any()})
           for cid, m in masks.items()}
    if len(_LEVEL_CACHE) > 8:
        _LEVEL_CACHE.clear()
    _LEVEL_CACHE[key] = out
    return out


def lumber_model(lab: np.ndarray, sample: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Robust centre and spread of the a/b colour of observed member tops (None: too few)."""
    ab = lab.reshape(-1, 3)[sample][:, 1:]
    if len(ab) < 500:
        return None
    med = np.median(ab, axis=0)
    mad = np.median(np.abs(ab - med), axis=0) * 1.4826
    return med, np.maximum(mad, 2.0)


def lumber_pixels(lab: np.ndarray, model: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Flat bool: pixels whose colour looks like lumber (the frame's own boards if known)."""
    flat = lab.reshape(-1, 3)
    if model is None:
        return lumber_like(flat)
    med, spread = model
    z = np.abs(flat[:, 1:] - med) / spread
    return (z.max(axis=1) <= 3.5) & (flat[:, 0] > 20)


def component_evidence(design: Design, raster: DesignRaster, surf: Surface,
                       lab: np.ndarray, settings: PerceptionSettings,
                       placements: dict[str, Placement] | None = None,
                       reg: Registration | None = None) -> list[ComponentEvidence]:
    """Per-component shares at top / table / occluded / no depth / lumber-coloured.

    Each share is measured where the camera sees the footprint at the height it is about:
    "at top" and "occluded" on the member's own top level, "at table" on the table plane.
    A member the registration found a little off its footprint (within a crew's
    tolerance) is measured where it lies; every member carries its placement keys.
    """
    placements = placements or {}
    pix = dict(footprint_pixels(design, raster))
    if reg is not None:
        for cid, pl in placements.items():
            if pl.status == "on_footprint" and pl.moved:
                pix[cid] = placed_pixels(reg, cid, pl.corners)
    near = local_levels(design, raster)
    table = surf.heights[0.0].ravel()
    by_level = {lv: surf.heights[lv].ravel() for lv in surf.levels}

    def level_of(top: float) -> float:
        return min(surf.levels, key=lambda lv: abs(lv - top))

    tol_cap = settings.height_tol_in * INCH

    def band(cid: str, lv: float) -> tuple[float, float]:
        """Tolerance above and below a member's top: half the gap to the levels its own
        footprint can show, at most ``height_tol_in``."""
        tol = level_tolerance(lv, near[cid] or surf.levels, tol_cap)
        return tol, tol

    sample_parts = []
    for c in design.components:
        top = c.geometry.z_range[1] * INCH
        lv = level_of(top)
        idx = pix[c.component_id]
        hv = by_level[lv][idx]
        hi, lo = band(c.component_id, lv)
        d = np.nan_to_num(hv, nan=-9.0) - top
        sample_parts.append(idx[(d <= hi) & (d >= -lo)])
    sample = np.unique(np.concatenate(sample_parts)) if sample_parts else np.zeros(0, int)
    model = lumber_model(lab, sample)
    flat_lab = lab.reshape(-1, 3)
    table_tol = settings.table_tol_in * INCH
    out = []
    for c in design.components:
        idx = pix[c.component_id]
        n = int(idx.size)
        if n == 0:
            out.append(ComponentEvidence(component_id=c.component_id,
                                         **_placement_keys(placements.get(c.component_id))))
            continue
        top = c.geometry.z_range[1] * INCH
        lv = level_of(top)
        hv = by_level[lv][idx]
        ok = np.isfinite(hv)
        tol, lo = band(c.component_id, lv)
        ht = table[idx]
        with np.errstate(invalid="ignore"):
            at_top = (hv - top <= tol) & (hv - top >= -lo)
            at_table = (ht <= min(table_tol, 0.5 * top)) & ~at_top
            occluded = hv > top + max(tol, settings.occluder_margin_in * INCH)
        med = float(np.nanmedian(hv)) / INCH if ok.any() else None
        out.append(ComponentEvidence(
            component_id=c.component_id, pixels=n,
            at_top=round(float(at_top.sum()) / n, 4),
            at_table=round(float(at_table.sum()) / n, 4),
            occluded=round(float(occluded.sum()) / n, 4),
            no_depth=round(float((~ok).sum()) / n, 4),
            lumber_color=round(float(lumber_pixels(flat_lab[idx], model).sum()) / n, 4),
            height_in=None if med is None else round(med, 2),
            **_placement_keys(placements.get(c.component_id)),
        ))
    return out


def _placement_keys(pl: Placement | None) -> dict:
    """The optional placement keys of one component's evidence (none without registration)."""
    if pl is None:
        return {}
    keys = pl.as_evidence()
    if pl.moved and pl.status in ("on_footprint", "misplaced"):
        keys["placed_corners"] = [[round(float(x), 3), round(float(y), 3)] for x, y in pl.corners]
    return keys
