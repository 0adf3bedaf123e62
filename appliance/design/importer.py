"""Design file -> members -> typed components -> component array A (SCM).

`import_design(path)` is the one entry point (docs/interfaces.md): DXF elevation drawings,
BTLx fabrication data and IFC models (by extension); every problem with the file is a
one-line :class:`BadInputError` naming the file.
"""

from __future__ import annotations

import logging
from pathlib import Path

from appliance.design import physical, scm, sizing
from appliance.design.audit import Audit
from appliance.design.classify import classify, orientation
from appliance.design.formats import Source, read_source
from appliance.design.model import Design, parse_design
from appliance.design.naming import name_components
from appliance.design.settings import DesignSettings
from appliance.design.topology import check_acyclic, connected, derive_rules
from appliance.errors import BadInputError

log = logging.getLogger(__name__)


def import_design(path: str | Path, settings: DesignSettings | None = None,
                  lumber: str | None = None) -> Design:
    """Read a wall design (DXF, BTLx or IFC) and return its component array as an SCM Design.

    ``lumber`` ('2x4', '38x89') is the command line's size: it beats the site settings and
    the drawing's text.
    """
    settings = settings or DesignSettings()
    audit = Audit(str(path))
    source = read_source(path, settings, audit)
    return build_design(source, settings, lumber, audit)


def build_design(source: Source, settings: DesignSettings, lumber: str | None,
                 audit: Audit) -> Design:
    """Type, name, size, z, mass, topology and rules -> the SCM Design."""
    src, members, tol = source.path, source.members, settings.tolerance_in
    roles = classify(members, tol)
    if not roles.bottom_plates:
        raise BadInputError(src, "no bottom plate: the frame has no horizontal member at its base")
    named = name_components(members, roles)
    if roles.blocking:
        audit.add("BLOCKING", f"{len(roles.blocking)} horizontal(s) between studs typed as blocking",
                  sorted(h for k in roles.blocking for h in members[k].handles))
    if roles.side_by_side:
        audit.add("DOUBLE_STUD", f"{len(roles.side_by_side)} studs stand side by side with "
                  "another (double studs, corner assemblies): each is its own component")
    wall, where = sizing.wall_size(source, settings, lumber, audit)
    sizing.size_members(named, source, wall, where, audit)
    z = {n.component_id: physical.z_range(n, members[n.member], settings) for n in named}
    links = connected(named, members, z, tol)
    rules = derive_rules(named, members, links, tol)
    prereq = {cid: sorted({r for rule in rs for r in rule["requires"]}) for cid, rs in rules.items()}
    check_acyclic(prereq, src)
    rect_no = {n.component_id: i for i, n in enumerate(named)}
    groups: dict[str | None, list[str]] = {}
    for n in named:
        if n.group_id:
            groups.setdefault(n.group_id, []).append(n.component_id)
    comps = []
    for n in named:
        m = members[n.member]
        mass = physical.mass_kg(m, z[n.component_id], settings.density_kg_m3)
        comp = scm.component(n, m, z[n.component_id], mass, settings.material, rect_no,
                             groups, links[n.component_id], rules[n.component_id])
        comp["lumber"] = {"size": m.lumber, "depth_in": round(z[n.component_id][1]
                                                              - z[n.component_id][0], 4),
                          "source": m.lumber_source}
        comps.append(comp)
    unexpected = [k for k in range(len(members)) if not roles.types[k]]
    if unexpected:
        audit.add("UNTYPED", f"{len(unexpected)} members could not be typed",
                  sorted(h for k in unexpected for h in members[k].handles),
                  level=logging.WARNING)
    constants = physical.constants(wall, where, settings)
    constants["units_decision"] = source.units_note
    constants["angled_members"] = sum(1 for m in members if orientation(m) == "a")
    constants["lumber_summary"] = sizing.summary(named, source)
    constants["import_audit"] = audit.entries
    data = {
        "frame_id": source.name,
        "wall_name": source.name,
        "units": "inch",
        "source_file": Path(src).name,
        "construction_constants": constants,
        "components": comps,
    }
    return parse_design(data, src)
