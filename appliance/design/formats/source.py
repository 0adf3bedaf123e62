"""What every design reader recovers from a file, before members are typed and named."""

from __future__ import annotations

from dataclasses import dataclass, field

from appliance.design.lumber import Lumber
from appliance.design.members import Member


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
