"""Assembly states for datasets: valid build orders from prerequisites, and human removals."""

from __future__ import annotations

import numpy as np

from appliance.design.model import Design


def random_build_order(design: Design, rng: np.random.Generator) -> list[str]:
    """A random order of all components in which every prerequisite comes first."""
    prereq = {c.component_id: set(c.prerequisites) for c in design.components}
    done: set[str] = set()
    order: list[str] = []
    ids = design.ids()
    while len(order) < len(ids):
        ready = [i for i in ids if i not in done and prereq[i] <= done]
        if not ready:  # a cycle in the rules: fall back to design order for the rest
            ready = [i for i in ids if i not in done][:1]
        pick = ready[int(rng.integers(len(ready)))]
        order.append(pick)
        done.add(pick)
    return order


def is_valid_state(design: Design, installed: set[str]) -> bool:
    """True when every installed component has all its prerequisites installed."""
    by_id = design.by_id()
    return all(set(by_id[i].prerequisites) <= installed for i in installed)


def build_state(design: Design, rng: np.random.Generator) -> list[str]:
    """A state reached by following a valid build order for a random number of steps."""
    order = random_build_order(design, rng)
    n = int(rng.integers(0, len(order) + 1))
    return order[:n]


def resting_on(design: Design) -> dict[str, set[str]]:
    """For each component, the components stacked on top of it (footprints overlap, z above)."""
    comps = design.components
    above: dict[str, set[str]] = {c.component_id: set() for c in comps}
    for low in comps:
        lx0, ly0, lx1, ly1 = low.bbox
        for high in comps:
            if high is low or high.geometry.z_range[0] < low.geometry.z_range[1] - 1e-6:
                continue
            hx0, hy0, hx1, hy1 = high.bbox
            overlap = max(0.0, min(lx1, hx1) - max(lx0, hx0)) * max(0.0, min(ly1, hy1) - max(ly0, hy0))
            if overlap > 0.5 * min((lx1 - lx0) * (ly1 - ly0), (hx1 - hx0) * (hy1 - hy0)):
                above[low.component_id].add(high.component_id)
    return above


def removal_state(design: Design, rng: np.random.Generator, max_removed: int = 3) -> list[str]:
    """A well advanced state from which a crew member took out a few components.

    Only members with nothing stacked on them can be taken out (a lower header ply cannot be
    pulled from under the upper one).
    """
    order = random_build_order(design, rng)
    n = int(rng.integers(max(1, len(order) // 2), len(order) + 1))
    built = order[:n]
    above = resting_on(design)
    removed: set[str] = set()
    k = int(rng.integers(1, min(max_removed, len(built)) + 1))
    for _ in range(k):
        present = set(built) - removed
        free = [c for c in built if c in present and not (above[c] & present)]
        if not free:
            break
        removed.add(free[int(rng.integers(len(free)))])
    return [c for c in built if c not in removed]


def draw_state(design: Design, rng: np.random.Generator, removal_share: float = 0.3) -> tuple[list[str], str]:
    """An assembly state and how it arose ("build" or "removal")."""
    if rng.random() < removal_share:
        return removal_state(design, rng), "removal"
    return build_state(design, rng), "build"
