"""BTLx (design2machine timber fabrication data) -> 3-D parts -> members.

Parts have ``Length`` (along the reference X vector), ``Height`` (along Y) and ``Width``
(along X x Y), in millimetres, placed by their first ``Transformation``'s reference point
and vectors. The XML is parsed by defusedxml: DTDs and entities are refused.
"""

from __future__ import annotations

from pathlib import Path
from xml.etree.ElementTree import Element, ParseError

import numpy as np

from appliance.design.audit import Audit
from appliance.design.formats.solid import Part, parts_to_source
from appliance.design.formats.source import Source
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError

MM = 1 / 25.4
MAX_BYTES = 64 * 1024 * 1024


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child(el: Element, name: str) -> Element | None:
    return next((c for c in el if _local(c.tag) == name), None)


def _parse(path: Path) -> Element:
    import defusedxml.ElementTree as safe
    from defusedxml import DefusedXmlException

    try:
        if path.stat().st_size > MAX_BYTES:
            raise BadInputError(path, f"larger than {MAX_BYTES // 2**20} MB: not a wall's BTLx")
        return safe.parse(str(path), forbid_dtd=True).getroot()
    except ParseError as exc:
        line, col = getattr(exc, "position", (0, 0))
        raise BadInputError(path, f"not well-formed XML (line {line}, column {col}: "
                                  f"{str(exc).split(':')[0]})") from None
    except DefusedXmlException as exc:
        raise BadInputError(path, f"refused: the XML declares a DTD or entities ({type(exc).__name__}); "
                                  "BTLx never needs them") from None
    except OSError as exc:
        raise BadInputError(path, f"cannot read: {exc.strerror or exc}") from None


def _vec(pos: Element, name: str, pid: str, path: Path) -> np.ndarray:
    el = _child(pos, name)
    if el is None:
        raise BadInputError(path, f"part {pid}: no {name} in its Position")
    try:
        v = np.array([float(el.attrib[k]) for k in ("X", "Y", "Z")])
    except (KeyError, ValueError):
        raise BadInputError(path, f"part {pid}: {name} needs numeric X, Y and Z") from None
    if not np.all(np.isfinite(v)):
        raise BadInputError(path, f"part {pid}: {name} is not finite")
    return v


def _part(el: Element, index: int, path: Path) -> Part:
    pid = el.get("SingleMemberNumber") or el.get("OrderNumber") or f"#{index}"
    try:
        length, width, height = (float(el.attrib[k]) * MM for k in ("Length", "Width", "Height"))
    except KeyError as exc:
        raise BadInputError(path, f"part {pid}: no {exc.args[0]} attribute") from None
    except ValueError:
        raise BadInputError(path, f"part {pid}: Length, Width and Height must be numbers") from None
    if not all(np.isfinite(v) and v > 0 for v in (length, width, height)):
        raise BadInputError(path, f"part {pid}: Length, Width and Height must be positive")
    trs = _child(el, "Transformations")
    tr = _child(trs, "Transformation") if trs is not None else None
    pos = _child(tr, "Position") if tr is not None else None
    if pos is None:
        raise BadInputError(path, f"part {pid}: no Transformations/Transformation/Position")
    origin = _vec(pos, "ReferencePoint", pid, path) * MM
    x, y = _vec(pos, "XVector", pid, path), _vec(pos, "YVector", pid, path)
    nx, ny = np.linalg.norm(x), np.linalg.norm(y)
    if nx < 1e-9 or ny < 1e-9 or abs(float(x @ y)) > 1e-3 * nx * ny:
        raise BadInputError(path, f"part {pid}: XVector and YVector must be non-zero and "
                                  "perpendicular")
    x, y = x / nx, y / ny
    z = np.cross(x, y)
    return Part(pid, origin, np.array([x * length, y * height, z * width]))


def read_btlx(path: Path, settings: DesignSettings, audit: Audit) -> Source:
    """The members of a BTLx file's parts (raw parts and processings are not members)."""
    root = _parse(path)
    if _local(root.tag) != "BTLx":
        raise BadInputError(path, f"not a BTLx file (the root element is <{_local(root.tag)}>)")
    project = _child(root, "Project")
    parts_el = _child(project, "Parts") if project is not None else None
    elements = [c for c in parts_el if _local(c.tag) == "Part"] if parts_el is not None else []
    if not elements:
        raise BadInputError(path, "no parts: the BTLx has no Project/Parts/Part")
    parts = [_part(el, i, path) for i, el in enumerate(elements)]
    seen: dict[str, int] = {}
    for p in parts:
        seen[p.part_id] = seen.get(p.part_id, 0) + 1
    for i, p in enumerate(parts):
        if seen[p.part_id] > 1:
            p.part_id = f"{p.part_id}#{i}"
    name = (project.get("Name") or "").strip() if project is not None else ""
    note = f"BTLx {root.get('Version', '?')}: millimetres ({len(parts)} parts)"
    return parts_to_source(parts, str(path), name or path.stem, note, settings, audit)
