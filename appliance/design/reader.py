"""Read a DXF drawing into flat drawing primitives (segments, closed outlines, texts).

Model space only; INSERTs are expanded recursively (nested, scaled, rotated, mirrored,
MINSERT arrays); annotation entities are kept only as text for construction hints.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from appliance.errors import BadInputError

log = logging.getLogger(__name__)

ANNOTATION = {"TEXT", "MTEXT", "DIMENSION", "ARC_DIMENSION", "LARGE_RADIAL_DIMENSION", "HATCH",
              "LEADER", "MLEADER", "MULTILEADER", "ATTRIB", "ATTDEF", "TOLERANCE", "SOLID",
              "POINT", "VIEWPORT", "IMAGE", "WIPEOUT", "ACAD_TABLE"}
MAX_DEPTH = 16
SOLID_LINETYPES = {"CONTINUOUS", ""}
# layers that carry no framing: sheathing, finishes, hidden and dashed construction lines
IGNORED_LAYER = re.compile(r"SHEATH|SHTG|OSB|PLYWOOD|GYP|DRYWALL|CLADDING|SIDING|INSUL|MEMBRANE|"
                           r"HIDDEN|DASHED|PHANTOM|WRB", re.IGNORECASE)


@dataclass
class Outline:
    """A closed polygon as drawn (one LWPOLYLINE/POLYLINE/closed LINE set), drawing units."""

    points: np.ndarray  # (N, 2)
    handle: str
    layer: str


@dataclass
class OpenPolyline:
    """A polyline that is not closed (its ends do not meet)."""

    points: np.ndarray
    handle: str
    layer: str


@dataclass
class Drawing:
    """Everything the importer needs from one DXF file, in drawing units."""

    source: str
    insunits: int
    starts: list[tuple[float, float]] = field(default_factory=list)
    ends: list[tuple[float, float]] = field(default_factory=list)
    handles: list[str] = field(default_factory=list)
    layers: list[str] = field(default_factory=list)
    outlines: list[Outline] = field(default_factory=list)
    open_polylines: list[OpenPolyline] = field(default_factory=list)
    texts: list[tuple[str, float]] = field(default_factory=list)  # (text, height)
    text_points: list[tuple[float, float]] = field(default_factory=list)  # insertion points
    skipped: dict[str, int] = field(default_factory=dict)
    dashed_layers: set[str] = field(default_factory=set)
    ignored_layers: dict[str, int] = field(default_factory=dict)  # layer -> entities ignored
    arcs: list[Outline] = field(default_factory=list)  # polylines with bulges (arc segments)
    mirrored: dict[str, float] = field(default_factory=dict)  # top INSERT -> length drawn mirrored
    length: float = 0.0  # total length of the segments

    def ignore(self, layer: str) -> None:
        """Count one entity left out because of its layer or linetype."""
        self.ignored_layers[layer] = self.ignored_layers.get(layer, 0) + 1

    def add_segment(self, p, q, handle: str, layer: str) -> None:
        """Record one straight piece (zero-length pieces are dropped)."""
        if abs(p[0] - q[0]) < 1e-12 and abs(p[1] - q[1]) < 1e-12:
            return
        self.starts.append((float(p[0]), float(p[1])))
        self.ends.append((float(q[0]), float(q[1])))
        self.handles.append(handle)
        self.layers.append(layer)
        self.length += float(np.hypot(p[0] - q[0], p[1] - q[1]))


def read_drawing(path: str | Path) -> Drawing:
    """Open the DXF and flatten model space; unreadable files are BadInputError."""
    import ezdxf

    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "no such file")
    try:
        doc = ezdxf.readfile(str(path))
    except ezdxf.DXFStructureError as exc:
        raise BadInputError(path, f"not a readable DXF file ({_short(exc)})") from None
    except ezdxf.DXFError as exc:
        raise BadInputError(path, f"not a readable DXF file ({_short(exc)})") from None
    except (UnicodeDecodeError, ValueError, IndexError, KeyError, EOFError) as exc:
        raise BadInputError(path, f"not a readable DXF file ({_short(exc)})") from None
    except OSError as exc:
        if exc.strerror is None and "not a DXF" in str(exc):
            raise BadInputError(path, "not a DXF file") from None
        raise BadInputError(path, f"cannot read: {exc.strerror or exc}") from None
    drawing = Drawing(source=str(path), insunits=int(doc.header.get("$INSUNITS", 0) or 0))
    drawing.dashed_layers = {layer.dxf.name for layer in doc.layers
                             if layer.dxf.get("linetype", "").upper() not in SOLID_LINETYPES}
    for entity in doc.modelspace():
        _flatten(entity, drawing, entity.dxf.handle, "0", 0)
    if drawing.skipped.get("dashed"):
        log.info("%s: ignored %d centre/hidden (non-continuous) entities", path,
                 drawing.skipped["dashed"])
    return drawing


def _short(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:120] or type(exc).__name__


def _layer(entity, parent_layer: str) -> str:
    layer = entity.dxf.get("layer", "0")
    return parent_layer if layer == "0" else layer


def _dashed(entity, layer: str, drawing: Drawing, parent_dashed: bool) -> bool:
    """Drawn with a centre / hidden / dashed linetype (grids, axes): not a member outline."""
    linetype = str(entity.dxf.get("linetype", "BYLAYER")).upper()
    if linetype == "BYLAYER":
        return layer in drawing.dashed_layers
    if linetype == "BYBLOCK":
        return parent_dashed
    return linetype not in SOLID_LINETYPES


def _flatten(entity, drawing: Drawing, handle: str, parent_layer: str, depth: int,
             parent_dashed: bool = False, mirrored: bool = False) -> None:
    """Add one entity (recursing into block references) to the drawing."""
    kind = entity.dxftype()
    layer = _layer(entity, parent_layer)
    dashed = _dashed(entity, layer, drawing, parent_dashed)
    if kind in {"LINE", "LWPOLYLINE", "POLYLINE"} and (dashed or IGNORED_LAYER.search(layer)):
        if dashed:
            drawing.skipped["dashed"] = drawing.skipped.get("dashed", 0) + 1
        drawing.ignore(layer)
        return
    if kind in {"LWPOLYLINE", "POLYLINE"} and _has_arc(entity):
        pts = [(v[0], v[1]) for v in (entity.vertices_in_wcs() if kind == "LWPOLYLINE"
                                      else entity.points_in_wcs())]
        drawing.arcs.append(Outline(np.array(pts, dtype=float), handle, layer))
        return
    before = drawing.length
    if kind == "LINE":
        drawing.add_segment(entity.dxf.start, entity.dxf.end, handle, layer)
    elif kind == "LWPOLYLINE":
        pts = [(v.x, v.y) for v in entity.vertices_in_wcs()]
        _add_polyline(drawing, pts, bool(entity.closed), handle, layer)
    elif kind == "POLYLINE":
        if entity.is_poly_face_mesh or entity.is_polygon_mesh:
            drawing.skipped[kind] = drawing.skipped.get(kind, 0) + 1
            return
        pts = [(v.x, v.y) for v in entity.points_in_wcs()]
        _add_polyline(drawing, pts, bool(entity.is_closed), handle, layer)
    elif kind == "INSERT":
        if depth >= MAX_DEPTH:
            raise BadInputError(drawing.source, f"block references nested deeper than {MAX_DEPTH}")
        for grid_index, insert in enumerate(entity.multi_insert()):
            flip = _mirrored(insert) if depth == 0 else mirrored
            for k, child in enumerate(insert.virtual_entities()):
                _flatten(child, drawing, f"{handle}:{grid_index}.{k}" if entity.mcount > 1
                         else f"{handle}:{k}", layer, depth + 1, dashed, flip)
    elif kind == "TEXT":
        drawing.texts.append((entity.dxf.get("text", ""), float(entity.dxf.get("height", 0) or 0)))
        drawing.text_points.append(_text_point(entity))
    elif kind == "MTEXT":
        drawing.texts.append((entity.plain_text(), float(entity.dxf.get("char_height", 0) or 0)))
        drawing.text_points.append(_text_point(entity))
    else:
        drawing.skipped[kind] = drawing.skipped.get(kind, 0) + 1
    if kind != "INSERT" and depth > 0 and mirrored and drawing.length > before:
        top = handle.split(":")[0]
        drawing.mirrored[top] = drawing.mirrored.get(top, 0.0) + drawing.length - before


def _has_arc(entity) -> bool:
    """A polyline with bulges: some of its segments are arcs."""
    if entity.dxftype() == "LWPOLYLINE":
        return bool(entity.has_arc)
    return any(abs(float(v.dxf.get("bulge", 0) or 0)) > 1e-9 for v in entity.vertices)


def _mirrored(insert) -> bool:
    """The block reference flips the drawing (negative determinant in the drawing plane)."""
    m = insert.matrix44()
    ux, uy = m.ux, m.uy
    return ux.x * uy.y - ux.y * uy.x < 0


def _add_polyline(drawing: Drawing, pts: list[tuple[float, float]], closed: bool, handle: str,
                  layer: str) -> None:
    """Decompose a polyline into segments; remember closed ones as outlines."""
    clean: list[tuple[float, float]] = []
    for p in pts:
        if not clean or abs(p[0] - clean[-1][0]) > 1e-9 or abs(p[1] - clean[-1][1]) > 1e-9:
            clean.append(p)
    if len(clean) < 2:
        return
    ends_meet = len(clean) > 2 and abs(clean[0][0] - clean[-1][0]) < 1e-9 and abs(
        clean[0][1] - clean[-1][1]) < 1e-9
    if ends_meet:
        clean.pop()
        closed = True
    if closed:
        clean = _drop_collinear(clean)
    n = len(clean)
    for k in range(n if closed else n - 1):
        drawing.add_segment(clean[k], clean[(k + 1) % n], handle, layer)
    if closed and n >= 3:
        drawing.outlines.append(Outline(np.array(clean, dtype=float), handle, layer))
    elif not closed and n >= 3:
        drawing.open_polylines.append(OpenPolyline(np.array(clean, dtype=float), handle, layer))


def _drop_collinear(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Remove vertices that lie on the straight edge between their neighbours."""
    changed = True
    while changed and len(pts) > 3:
        changed = False
        n = len(pts)
        for k in range(n):
            (ax, ay), (bx, by), (cx, cy) = pts[k - 1], pts[k], pts[(k + 1) % n]
            cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
            scale = max(abs(cx - ax), abs(cy - ay), 1e-12)
            if abs(cross) <= 1e-9 * scale * scale:
                pts = pts[:k] + pts[k + 1:]
                changed = True
                break
    return pts


def _text_point(entity) -> tuple[float, float]:
    """Where a TEXT / MTEXT sits (its alignment point when it has one), WCS."""
    point = entity.dxf.get("align_point") if entity.dxftype() == "TEXT" else None
    if point is None or (entity.dxf.get("halign", 0) == 0 and entity.dxf.get("valign", 0) == 0):
        point = entity.dxf.get("insert", (0.0, 0.0))
    try:
        wcs = entity.ocs().to_wcs(point)
        return (float(wcs[0]), float(wcs[1]))
    except AttributeError:
        return (float(point[0]), float(point[1]))
