"""Author a wall as a DXF shop drawing in a chosen drawing style (ezdxf).

Used by configs/designs/generate_reference.py, the tests (drawings in other styles) and the
benchmark. The importer does not use this module: it must read any drawing, not just ours.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import ezdxf
import numpy as np
from ezdxf.enums import TextEntityAlignment

from appliance.design.walls import WallMember

UNIT_FACTORS = {"inch": 1.0, "foot": 1 / 12, "mm": 25.4, "cm": 2.54, "m": 0.0254}
INSUNITS_CODES = {"inch": 1, "foot": 2, "mm": 4, "cm": 5, "m": 6}
ROLE_LAYERS = {"plate": "PLATES", "stud": "STUDS", "opening": "OPENING", "header": "HEADER",
               "brace": "BRACING", "blocking": "BLOCKING"}


@dataclass
class DrawingStyle:
    """How members are drawn: units, origin, entity kinds, annotation."""

    units: str = "inch"
    insunits: int | None = -1  # -1: the code matching `units`; None: leave $INSUNITS unset (0)
    origin: tuple[float, float] = (0.0, 0.0)  # drawing-unit position of the wall's lower left
    # per member role: lwpolyline | lines | polyline | block
    kinds: dict[str, str] = field(default_factory=lambda: {
        "plate": "lwpolyline", "stud": "lines", "opening": "lwpolyline", "header": "lwpolyline",
        "brace": "lwpolyline"})
    split_lines: bool = True  # split LINE edges where other members' edges cross them
    block_transform: str = "rotated"  # plain | rotated | mirrored | scaled (for kind "block")
    nest: bool = False  # put everything in a wall block, inserted scaled into model space
    annotate: bool = True  # TEXT labels, DIMENSIONs, title block border
    title: str = "Gable Wall Framing - Frame 1"
    lumber_note: str = "2x6 SPF @ 24 in O.C."
    general_note: str = "ALL FRAMING 2x6 SPF UNLESS NOTED. HEADER (2) 2x10."
    ply_layers: bool = True  # plies on their own layers (HEADER_PLY2, ...); False: one layer
    rotation_deg: float = 0.0  # the whole wall drawn turned about the origin
    mirror_y: bool = False  # with nest: the wall block inserted upside down (yscale -1)
    labels: bool = True  # member labels (with annotate)


def write_drawing(members: list[WallMember], path: str | Path, style: DrawingStyle | None = None) -> Path:
    """Write the members as a DXF shop drawing in the given style; returns the path."""
    style = style or DrawingStyle()
    factor = UNIT_FACTORS[style.units]
    doc = ezdxf.new("R2010", setup=True)
    code = INSUNITS_CODES[style.units] if style.insunits == -1 else (style.insunits or 0)
    doc.header["$INSUNITS"] = code
    for name in ("PLATES", "STUDS", "OPENING", "HEADER", "HEADER_PLY2", "HEADER_PLY3", "BRACING",
                 "BLOCKING", "TEXT", "DIMS", "TITLE"):
        if name not in doc.layers:
            doc.layers.add(name)
    msp = doc.modelspace()
    if style.nest:
        target: Any = doc.blocks.new("WALL_FRAME")
        scale, offset = factor, np.array(style.origin)
        to_units = lambda p: (p[0], p[1])  # noqa: E731 - the wall block is drawn in inches
    else:
        target = msp
        scale, offset = 1.0, np.array(style.origin)
        c, sn = np.cos(np.radians(style.rotation_deg)), np.sin(np.radians(style.rotation_deg))
        to_units = lambda p: (  # noqa: E731
            float((c * p[0] - sn * p[1]) * factor + offset[0]),
            float((sn * p[0] + c * p[1]) * factor + offset[1]))
    edges = None
    if style.split_lines:
        raw = _all_edges(members)
        edges = (np.array([r[0] for r in raw]),
                 np.array([to_units(r[1]) for r in raw], dtype=float),
                 np.array([to_units(r[2]) for r in raw], dtype=float))
    for index, member in enumerate(members):
        kind = style.kinds.get(member.role, "lwpolyline")
        for ply in range(member.plies):
            layer = ROLE_LAYERS[member.role] if ply == 0 or not style.ply_layers \
                else f"HEADER_PLY{ply + 1}"
            pts = [to_units(p) for p in member.corners]
            if kind == "lines":
                _add_lines(target, pts, layer, edges, index)
            elif kind == "polyline":
                target.add_polyline2d(pts, close=True, dxfattribs={"layer": layer})
            elif kind == "block":
                _add_block(doc, target, member, layer, style, to_units, factor if not style.nest else 1.0)
            else:
                target.add_lwpolyline(pts, close=True, dxfattribs={"layer": layer})
    if style.nest:
        msp.add_blockref("WALL_FRAME", tuple(offset), dxfattribs={
            "xscale": scale, "yscale": -scale if style.mirror_y else scale, "layer": "0",
            "rotation": style.rotation_deg})
    if style.annotate:
        _annotate(msp, members, style, factor)
    path = Path(path)
    doc.saveas(path)
    return path


def _all_edges(members: list[WallMember]) -> list[tuple[int, np.ndarray, np.ndarray]]:
    out = []
    for i, m in enumerate(members):
        pts = np.array(m.corners, dtype=float)
        for k in range(len(pts)):
            out.append((i, pts[k], pts[(k + 1) % len(pts)]))
    return out


def _split_points(a: np.ndarray, b: np.ndarray, edges, own: int) -> list[float]:
    """Parameters t in (0, 1) where other members' edges cross segment a-b."""
    owners, p, q = edges
    d = b - a
    e = q - p
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    ok = (np.abs(den) > 1e-9) & (owners != own)
    w = p - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
        s = (w[:, 0] * d[1] - w[:, 1] * d[0]) / den
    hit = ok & (t > 1e-6) & (t < 1 - 1e-6) & (s >= -1e-9) & (s <= 1 + 1e-9)
    return sorted({round(float(v), 9) for v in t[hit]})


def _add_lines(target, pts, layer, edges, index) -> None:
    """Four separate LINEs, split where other members' edges cross them."""
    n = len(pts)
    for k in range(n):
        a, b = np.array(pts[k]), np.array(pts[(k + 1) % n])
        ts = [0.0, 1.0]
        if edges is not None:
            ts = [0.0, *_split_points(a, b, edges, index), 1.0]
        for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
            p, q = a + (b - a) * t0, a + (b - a) * t1
            target.add_line(tuple(p), tuple(q), dxfattribs={"layer": layer})


def _add_block(doc, target, member: WallMember, layer: str, style: DrawingStyle, to_units,
               unit_scale: float) -> None:
    """One INSERT per member; the block is drawn so that the insert's transform restores it."""
    pts = np.array(member.corners, dtype=float)
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    axis_rect = len(pts) == 4 and all(
        abs(pts[k][0] - pts[(k + 1) % 4][0]) < 1e-9 or abs(pts[k][1] - pts[(k + 1) % 4][1]) < 1e-9
        for k in range(4))
    mode = style.block_transform if axis_rect else "plain"
    local = pts - [x0, y0]
    w, h = x1 - x0, y1 - y0
    attribs: dict = {"layer": layer}
    insert = (x0, y0)
    if mode == "rotated" and h > w:
        insert = (x0 + w, y0)
        # drawn lying along x, inserted rotated by 90 degrees about its lower-right corner
        local = np.array([[y, w - x] for x, y in local])
        attribs["rotation"] = 90.0
    elif mode == "mirrored":
        local = np.array([[-x, y] for x, y in local])
        attribs["xscale"] = -1.0
    elif mode == "scaled":
        local = local / [w, h]
        attribs["xscale"], attribs["yscale"] = w, h
    if unit_scale != 1.0:
        for key in ("xscale", "yscale"):
            attribs[key] = attribs.get(key, 1.0) * unit_scale
    name = f"M{len(doc.blocks)}_{member.label.replace(' ', '_') or 'MEMBER'}"
    block = doc.blocks.new(name)
    block.add_lwpolyline([tuple(p) for p in local], close=True, dxfattribs={"layer": "0"})
    target.add_blockref(name, to_units(insert), dxfattribs=attribs)


def _annotate(msp, members: list[WallMember], style: DrawingStyle, factor: float) -> None:
    """Member labels, overall dimensions and a title-block border, as a drafter adds them."""
    ox, oy = style.origin
    pts = np.array([p for m in members for p in m.corners])
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    cs, sn = np.cos(np.radians(style.rotation_deg)), np.sin(np.radians(style.rotation_deg))
    u = lambda x, y: (float((cs * x - sn * y) * factor + ox),  # noqa: E731
                      float((sn * x + cs * y) * factor + oy))
    h = 1.2 * factor
    for m in members if style.labels else []:
        c = np.mean(np.array(m.corners), axis=0)
        text = msp.add_text(m.label, height=h, dxfattribs={"layer": "TEXT"})
        text.set_placement(u(c[0], c[1]), align=TextEntityAlignment.MIDDLE_CENTER)
    dims = [((x0, y0), (x1, y0), (0, -12), 0), ((x0, y0), (x0, y1), (-12, 0), 90)]
    for p1, p2, (dx, dy), angle in dims:
        base = u(p1[0] + dx, p1[1] + dy)
        dim = msp.add_linear_dim(base=base, p1=u(*p1), p2=u(*p2), angle=angle, dimstyle="EZDXF",
                                 dxfattribs={"layer": "DIMS"})
        dim.render()
    bx0, by0, bx1, by1 = x0 - 30, y0 - 50, x1 + 30, y1 + 20
    border = [u(bx0, by0), u(bx1, by0), u(bx1, by1), u(bx0, by1)]
    msp.add_lwpolyline(border, close=True, dxfattribs={"layer": "TITLE"})
    tx0 = bx1 - 110
    for a, b in (((tx0, by0), (tx0, by0 + 30)), ((tx0, by0 + 30), (bx1, by0 + 30)),
                 ((tx0, by0 + 15), (bx1, by0 + 15))):
        msp.add_line(u(*a), u(*b), dxfattribs={"layer": "TITLE"})
    for text_value, y, th in ((style.title, by0 + 20, 3.0), (style.lumber_note, by0 + 5, 2.5)):
        text = msp.add_text(text_value, height=th * factor, dxfattribs={"layer": "TITLE"})
        text.set_placement(u(tx0 + 5, y), align=TextEntityAlignment.LEFT)
    note = msp.add_mtext(style.general_note,
                         dxfattribs={"layer": "TEXT", "char_height": 2 * factor})
    note.set_location(u(bx0 + 5, by0 + 10))
