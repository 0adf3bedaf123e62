"""Member depth (the z extent on the table) and where it came from.

Order (contracts.md): the command line, the site configuration's ``design_import``, text in
the drawing (a label attached to a member sizes that member only; notes size the wall),
the default. Built-up members take their z extent from their plies; a 3-D model gives
every member's depth itself unless the command line or the site says otherwise.
"""

from __future__ import annotations

from appliance.design import lumber as lum
from appliance.design.audit import Audit
from appliance.design.formats import Source
from appliance.design.lumber import Lumber
from appliance.design.naming import Named
from appliance.design.settings import DesignSettings

PLY_TYPES = {"header"}
FLAT_TYPES = {"stud", "king_stud", "trimmer", "cripple"}


def wall_size(source: Source, settings: DesignSettings, override: str | None,
              audit: Audit) -> tuple[Lumber, str]:
    """The wall lumber and its source (command_line, site_config, drawing_note,
    drawing_label, model, default)."""
    if override:
        found, where = lum.parse_size(override), "command_line"
    elif "lumber" in settings.model_fields_set:
        found, where = lum.parse_size(settings.lumber, "design_import.lumber"), "site_config"
    else:
        noted = lum.wall_lumber(source.notes)
        labelled = lum.wall_lumber([t for ts in source.labels.values() for t in ts])
        if noted is not None:
            (found, text), where = noted, "drawing_note"
        elif labelled is not None:
            (found, text), where = labelled, "drawing_label"
        else:
            found, where = lum.parse_size(settings.lumber, "design_import.lumber"), "default"
    said = {"command_line": "the command line (--lumber)", "site_config": "the site "
            "configuration (design_import.lumber)", "default": "the default (nothing in the "
            "drawing names the wall lumber)", "drawing_note": f"the drawing's notes ({text!r})"
            if where == "drawing_note" else "", "drawing_label": f"the member labels ({text!r})"
            if where == "drawing_label" else ""}[where]
    if source.solid and where in {"drawing_note", "drawing_label", "default"}:
        found = source.wall_lumber or found
        audit.add("LUMBER_MODEL", "member depths from the model's geometry; "
                  f"{found.name} ({found.depth_in:g} in) is the most common")
        return found, "model"
    if source.solid:
        audit.add("LUMBER_WALL", f"wall lumber {found.name} ({found.depth_in:g} in deep) from "
                  f"{said}, overriding the depths in the model")
        return found, where
    audit.add("LUMBER_WALL", f"wall lumber {found.name} ({found.depth_in:g} in deep) from {said}")
    return found, where


def size_members(named: list[Named], source: Source, wall: Lumber, where: str,
                 audit: Audit) -> None:
    """Set every member's depth_in, lumber and lumber_source."""
    members = source.members
    typed = {n.member: n.type for n in named}
    for k, m in enumerate(members):
        ctype = typed.get(k, "")
        label = next((size for t in source.labels.get(k, [])
                      for size, _ in lum.mentions(t)), None)
        if where == "model":  # depth_in and z_plies were set by the reader
            across = sorted((m.width, m.depth_in or 0.0))  # a header shows its depth in elevation
            m.lumber = lum.name_of(across[0], across[1])
            m.lumber_source = "model"
            continue
        m.depth_in, m.lumber, m.lumber_source = wall.depth_in, wall.name, where
        if ctype in FLAT_TYPES and m.width > wall.thickness_in + 0.05 \
                and abs(m.width - wall.depth_in) <= 0.05:
            m.depth_in = wall.thickness_in  # a corner stud turned flat: its face shows
            c = m.corners.mean(axis=0)
            audit.add("FLAT_STUD", f"{ctype} near ({c[0]:.2f}, {c[1]:.2f}) is {m.width:g} in wide "
                      f"in the elevation: laid flat, {wall.thickness_in:g} in thick from the "
                      "table", sorted(m.handles))
            continue
        if ctype in PLY_TYPES or m.plies > 1:
            m.lumber_source = "plies"
            m.lumber = lum.nominal_for(m.width, wall)
            if label is not None:
                m.lumber = label.name
                if abs(label.depth_in - m.width) > 0.05:
                    audit.add("LUMBER_LABEL_IGNORED", f"{ctype} labelled {label.name} is drawn "
                              f"{m.width:g} in deep, not {label.depth_in:g} in: drawing kept",
                              sorted(m.handles))
            continue
        if label is None or label == wall:
            continue
        if where in {"command_line", "site_config"}:
            audit.add("LUMBER_LABEL_IGNORED", f"{ctype or 'member'} labelled {label.name} sized "
                      f"{wall.name} by {where}", sorted(m.handles))
            continue
        m.depth_in, m.lumber, m.lumber_source = label.depth_in, label.name, "drawing_label"
        audit.add("LUMBER_MEMBER", f"{ctype or 'member'} labelled {label.name}: this member "
                  f"{label.depth_in:g} in deep", sorted(m.handles))


def summary(named: list[Named], source: Source) -> str:
    """'2x4 (command_line) x 31, plies x 2' for the import printout."""
    counts: dict[str, int] = {}
    for n in named:
        m = source.members[n.member]
        key = f"{m.lumber} ({m.lumber_source})" if m.lumber_source != "plies" else \
            f"{m.lumber or 'built-up'} plies"
        counts[key] = counts.get(key, 0) + 1
    return ", ".join(f"{k} x {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
