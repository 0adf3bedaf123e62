"""Design file formats: each reader ends in the same member list classify/naming take.

DXF elevation drawings (:mod:`.dxf`), BTLx fabrication data (:mod:`.btlx`) and IFC
building models (:mod:`.ifc`). 3-D formats go through :mod:`.solid`, which lays the wall
plane on the table and gives each member its own z range.
"""

from __future__ import annotations

from pathlib import Path

from appliance.design.audit import Audit
from appliance.design.formats.source import Source
from appliance.design.settings import DesignSettings
from appliance.errors import BadInputError

__all__ = ["Source", "read_source"]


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
