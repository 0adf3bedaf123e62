"""The component array A and its JSON form, the SCM (`components.json`, contracts.md).

Every stage after design import reads designs through :func:`load_design`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.errors import BadInputError

ComponentType = Literal[
    "bottom_plate",
    "top_plate",
    "stud",
    "king_stud",
    "trimmer",
    "header",
    "sill_plate",
    "cripple",
    "diagonal_brace",
    "blocking",
]
COMPONENT_TYPES: tuple[str, ...] = ComponentType.__args__  # type: ignore[attr-defined]

# Appendix A: design colours are semantically fixed (RGB).
TYPE_COLORS: dict[str, tuple[int, int, int]] = {
    "stud": (0, 255, 255),
    "bottom_plate": (255, 165, 0),
    "top_plate": (255, 255, 0),
    "header": (255, 0, 0),
    "king_stud": (0, 0, 255),
    "trimmer": (0, 255, 0),
    "diagonal_brace": (255, 0, 255),
    "cripple": (138, 43, 226),
    "sill_plate": (0, 128, 0),
    "blocking": (139, 69, 19),
}


class _Open(BaseModel):
    """SCM objects accept extra keys (contracts may be extended, never narrowed)."""

    model_config = ConfigDict(extra="allow")


class Geometry(_Open):
    bounding_box: list[float] = Field(..., min_length=4, max_length=4)
    corners: list[list[float]] = Field(..., min_length=4, max_length=4)
    z_range: list[float] = Field(..., min_length=2, max_length=2)
    length: float
    width: float
    orientation_deg: float
    center: list[float] = Field(..., min_length=2, max_length=2)


class Layer(_Open):
    group_id: str | None = None
    index: int = 1


class Topology(_Open):
    connected_to: list[str] = Field(default_factory=list)
    prerequisites: list[str] = Field(default_factory=list)


class Physical(_Open):
    mass_kg: float = Field(..., ge=0)
    material: str


class Component(_Open):
    component_id: str = Field(..., min_length=1)
    type: ComponentType
    dxf_entity_id: list[str] | str
    geometry: Geometry
    layer: Layer = Field(default_factory=Layer)
    topology: Topology = Field(default_factory=Topology)
    physical: Physical

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        x0, y0, x1, y1 = self.geometry.bounding_box
        return (x0, y0, x1, y1)

    @property
    def mass(self) -> float:
        return self.physical.mass_kg

    @property
    def prerequisites(self) -> list[str]:
        return self.topology.prerequisites


class Design(_Open):
    frame_id: str
    wall_name: str
    units: Literal["inch"] = "inch"
    construction_constants: dict[str, Any] = Field(default_factory=dict)
    components: list[Component]

    def by_id(self) -> dict[str, Component]:
        return {c.component_id: c for c in self.components}

    def ids(self) -> list[str]:
        return [c.component_id for c in self.components]

    def extent(self) -> tuple[float, float, float, float]:
        """Overall footprint bounding box of all members, inches."""
        boxes = [c.geometry.bounding_box for c in self.components]
        return (
            min(b[0] for b in boxes),
            min(b[1] for b in boxes),
            max(b[2] for b in boxes),
            max(b[3] for b in boxes),
        )


def parse_design(data: Any, source: str | Path) -> Design:
    """Validate SCM data; unknown prerequisite ids and duplicate ids are bad input."""
    try:
        design = Design.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"])
        raise BadInputError(source, f"not a valid components.json: {key}: {err['msg']}") from None
    seen: set[str] = set()
    for comp in design.components:
        if comp.component_id in seen:
            raise BadInputError(source, f"duplicate component_id {comp.component_id!r}")
        seen.add(comp.component_id)
    for comp in design.components:
        for ref in comp.topology.prerequisites + comp.topology.connected_to:
            if ref not in seen:
                raise BadInputError(
                    source, f"component {comp.component_id!r} refers to unknown id {ref!r}"
                )
    if not design.components:
        raise BadInputError(source, "the design has no components")
    return design


def load_design(path: str | Path) -> Design:
    """Read `components.json`; any problem is a one-line :class:`BadInputError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise BadInputError(path, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise BadInputError(path, "not a UTF-8 JSON file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BadInputError(path, f"invalid JSON at line {exc.lineno}: {exc.msg}") from None
    return parse_design(data, path)


def save_design(design: Design, path: str | Path) -> None:
    """Write `components.json` atomically (never leaves a half-written file)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(design.model_dump(mode="json"), indent=2) + "\n", encoding="utf-8")
    tmp.replace(path)
