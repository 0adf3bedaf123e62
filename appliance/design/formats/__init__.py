"""Design file formats: each reader ends in the same member list classify/naming take.

DXF elevation drawings (:mod:`.dxf`), BTLx fabrication data (:mod:`.btlx`) and IFC
building models (:mod:`.ifc`). 3-D formats go through :mod:`.solid`, which lays the wall
plane on the table and gives each member its own z range.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from appliance.design.audit import Audit
from appliance.design.lumber import Lumber
from appliance.design.members import Member
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError


@dataclass
class Source:
    """What a reader recovered: members (inches, design frame), labels, notes, the title."""

    path: str
    name: str
    members: list[Member]
    labels: dict[int, list[str]] = field(default_factory=dict)  # member index -> texts
    notes: list[str] = field(default_factory=list)  # texts about the whole wall
    units_note: str = ""
    solid: bool = False  # members carry their own z ranges (3-D model)
    wall_lumber: Lumber | None = None  # a 3-D model's most common member size


def read_source(path: str | Path, settings: DesignSettings, audit: Audit) -> Source:
    """Pick the reader by the file's extension (DXF when unknown)."""
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "no such file")
    suffix = path.suffix.lower()
    if suffix == ".btlx":
        from appliance.design.formats.btlx import read_btlx

        return read_btlx(path, settings, audit)
    if suffix in {".ifc", ".ifczip"}:
        from appliance.design.formats.ifc import read_ifc

        return read_ifc(path, settings, audit)
    from appliance.design.formats.dxf import read_dxf

    return read_dxf(path, settings, audit)
