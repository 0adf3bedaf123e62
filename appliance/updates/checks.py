"""Checks a staged design must pass before it may be held as pending."""

from __future__ import annotations

from typing import Any

from appliance.design.model import Design


def design_problems(design: Design, team: Any) -> list[str]:
    """Why this design cannot be built here: cyclic rules, unreachable members, too heavy."""
    from appliance.design.topology import check_acyclic
    from appliance.errors import BadInputError
    from appliance.planning.capability import Capability
    from appliance.planning.frontier import frontier_from_scratch, prerequisites_of

    problems: list[str] = []
    prereq = {c.component_id: list(c.topology.prerequisites) for c in design.components}
    try:
        check_acyclic(prereq, design.frame_id)
    except BadInputError as exc:
        return [f"the assembly rules have a cycle: {exc.problem}"]
    prerequisites = prerequisites_of(design)
    done: set[str] = set()
    while True:
        step = frontier_from_scratch(prerequisites, done)
        if not step:
            break
        done |= step
    unreachable = sorted(set(design.ids()) - done)
    if unreachable:
        problems.append(f"{len(unreachable)} components can never be reached: "
                        f"{', '.join(unreachable[:5])}")
    if team is not None:
        cap = Capability(design, team)
        everyone = frozenset(cap.robots)
        heavy = [f"{cid} ({cap.why_infeasible(cid, everyone, frozenset())})"
                 for cid in design.ids() if not cap.smallest_coalitions(cid, everyone)]
        if heavy:
            problems.append(f"the team cannot install {len(heavy)} components: "
                            f"{'; '.join(heavy[:3])}")
    return problems
