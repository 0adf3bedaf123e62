"""The assembly rules A^dk as data: prerequisites, layer groups, openings and a small rule table.

Nothing here is a code path per member type: the reconciliation operator reads a
:class:`RuleSet` built from the SCM's own ``dk``, ``layer`` and ``opening`` keys plus the
rule table below (which types share layers, which member implies which framing).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

from appliance.design.model import Component, Design

#: Paper Sec. 3.4, multi-layer installation rule: a layer group of one of these types is
#: installed as a whole (unless a layer is seen to be absent).
MULTI_LAYER_TYPES: tuple[str, ...] = ("bottom_plate", "top_plate", "header", "sill_plate")


@dataclass(frozen=True)
class DependencyRule:
    """A detected ``trigger`` member implies the ``implies`` members of the same opening."""

    code: str
    trigger: str
    implies: tuple[str, ...]
    anchor_types: tuple[str, ...]
    description: str


#: Paper Sec. 3.4, structural dependency rule (the rule table; extend here, not in code).
DEPENDENCY_RULES: tuple[DependencyRule, ...] = (
    DependencyRule(
        code="DEP_HEADER_FRAMING",
        trigger="header",
        implies=("king_stud", "trimmer"),
        anchor_types=("king_stud", "trimmer", "sill_plate", "cripple"),
        description="a detected header implies its opening's king studs and trimmers",
    ),
)


@dataclass(frozen=True)
class Requirement:
    """One A^dk entry: ``component_id`` requires ``requires`` (support, attachment or layer)."""

    component_id: str
    rule: str
    requires: tuple[str, ...]
    relation: str


@dataclass
class RuleSet:
    """Everything the reconciliation operator needs to know about one design."""

    ids: tuple[str, ...]
    types: dict[str, str]
    requirements: dict[str, tuple[Requirement, ...]]
    prerequisites: dict[str, frozenset[str]]
    dependents: dict[str, frozenset[str]]
    layer_groups: dict[str, tuple[str, ...]]
    openings: dict[str, tuple[str, ...]]
    opening_of: dict[str, str | None]
    neighbours: dict[str, frozenset[str]]
    dependency_rules: tuple[DependencyRule, ...] = field(default=DEPENDENCY_RULES)

    def group_of(self, cid: str) -> str | None:
        """The multi-layer group a component belongs to, if any."""
        for gid, members in self.layer_groups.items():
            if cid in members:
                return gid
        return None


def _requirements(comp: Component) -> tuple[Requirement, ...]:
    """A component's A^dk entries; without ``dk`` its topology.prerequisites are supports."""
    raw = getattr(comp, "dk", None)
    out: list[Requirement] = []
    if isinstance(raw, list) and raw:
        for entry in raw:
            if not isinstance(entry, dict):
                continue
            requires = tuple(str(r) for r in entry.get("requires", []) or [])
            out.append(Requirement(comp.component_id, str(entry.get("rule", "dk")), requires,
                                   str(entry.get("relation", "support"))))
    if not out and comp.topology.prerequisites:
        out.append(Requirement(comp.component_id, "prerequisites",
                               tuple(comp.topology.prerequisites), "support"))
    return tuple(out)


def opening_of(comp: Component) -> str | None:
    """The opening a component frames (SCM ``opening`` key), or None."""
    value = getattr(comp, "opening", None)
    return str(value) if value else None


def build_rules(design: Design) -> RuleSet:
    """Build the rule set of a design from its SCM keys and the rule table."""
    ids = tuple(design.ids())
    known = set(ids)
    types: dict[str, str] = {c.component_id: c.type for c in design.components}
    requirements: dict[str, tuple[Requirement, ...]] = {}
    prereq: dict[str, frozenset[str]] = {}
    dependents: dict[str, set[str]] = defaultdict(set)
    for comp in design.components:
        reqs = _requirements(comp)
        requirements[comp.component_id] = reqs
        pre = frozenset(r for q in reqs for r in q.requires if r in known and r != comp.component_id)
        prereq[comp.component_id] = pre
        for p in pre:
            dependents[p].add(comp.component_id)
    groups: dict[str, list[str]] = defaultdict(list)
    for comp in design.components:
        if comp.layer.group_id and comp.type in MULTI_LAYER_TYPES:
            groups[comp.layer.group_id].append(comp.component_id)
    layer_groups = {g: tuple(sorted(m)) for g, m in groups.items() if len(m) > 1}
    openings: dict[str, list[str]] = defaultdict(list)
    opening_map: dict[str, str | None] = {}
    for comp in design.components:
        op = opening_of(comp)
        opening_map[comp.component_id] = op
        if op:
            openings[op].append(comp.component_id)
    neighbours: dict[str, frozenset[str]] = {}
    for comp in design.components:
        cid = comp.component_id
        near = set(comp.topology.connected_to) | prereq[cid] | dependents[cid]
        neighbours[cid] = frozenset(n for n in near if n in known and n != cid)
    return RuleSet(
        ids=ids,
        types=types,
        requirements=requirements,
        prerequisites=prereq,
        dependents={c: frozenset(dependents.get(c, set())) for c in ids},
        layer_groups=layer_groups,
        openings={o: tuple(sorted(m)) for o, m in openings.items()},
        opening_of=opening_map,
        neighbours=neighbours,
    )
