"""The importer's decisions as one list with stable codes (like ezdxf's auditor).

Every style decision (units, plies, lumber source, rotation, ignored layers) is recorded
as ``{"code", "message", "entities"}`` in ``construction_constants.import_audit`` and logged.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

log = logging.getLogger("appliance.design.audit")

# code -> what it means (docs/design-import.md lists these)
CODES = {
    "UNITS": "drawing units and the scale to inches",
    "PLY_OUTLINES": "coincident outlines taken as the plies of one built-up member",
    "PLY_LAYERS": "a member drawn again on other layers taken as plies",
    "PLY_LABEL": "plies taken from a label beside a single outline",
    "PLY_LABEL_CONFLICT": "a ply label that contradicts the outlines (outlines win)",
    "NEAR_COINCIDENT": "outlines a little apart (within drafting tolerance) merged",
    "LUMBER_WALL": "the wall lumber and where it came from",
    "LUMBER_MEMBER": "a label attached to one member sizes that member only",
    "LUMBER_LABEL_IGNORED": "a member label that does not decide the size (header plies, override)",
    "LUMBER_MODEL": "member depths taken from the 3-D model",
    "ROTATED": "the wall was drawn rotated and is normalised into the design frame",
    "MIRRORED": "the wall was drawn mirrored and is normalised into the design frame",
    "IGNORED_LAYER": "entities on hidden/dashed or sheathing layers ignored",
    "DETACHED": "rectangles not touching the frame ignored (title block, details)",
    "BLOCKING": "mid-height horizontals between studs typed as blocking",
    "DOUBLE_STUD": "studs side by side (double studs, corner assemblies)",
    "FLAT_STUD": "a vertical as wide as the wall is deep: a corner stud laid flat",
    "WALL_PLANE": "how a 3-D model's wall plane was laid on the table",
    "ASSEMBLY": "parts grouped into one wall assembly",
    "UNTYPED": "members that fit no role",
}


@dataclass
class Audit:
    """Decisions of one import, in the order they were taken."""

    source: str
    entries: list[dict] = field(default_factory=list)

    def add(self, code: str, message: str, entities: list[str] | None = None,
            level: int = logging.INFO) -> None:
        """Record (and log) one decision; ``code`` must be one of :data:`CODES`."""
        if code not in CODES:
            raise KeyError(code)
        self.entries.append({"code": code, "message": message,
                             "entities": sorted(entities or [])[:12]})
        log.log(level, "%s: %s: %s", self.source, code, message)

    def codes(self) -> list[str]:
        """The codes recorded, in order."""
        return [e["code"] for e in self.entries]
