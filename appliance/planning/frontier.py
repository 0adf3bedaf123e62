"""The admissible frontier T_t (eq. 1), kept incrementally as components come and go."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from appliance.design.model import Design


@dataclass(frozen=True)
class FrontierDelta:
    """What changed in T_t with one state update."""

    added: frozenset[str] = field(default_factory=frozenset)
    removed: frozenset[str] = field(default_factory=frozenset)

    def __bool__(self) -> bool:
        return bool(self.added or self.removed)


NO_CHANGE = FrontierDelta()


def prerequisites_of(design: Design) -> dict[str, tuple[str, ...]]:
    """Pre(v_i) for every component, from the SCM's topology.prerequisites."""
    return {c.component_id: tuple(c.topology.prerequisites) for c in design.components}


class Frontier:
    """T_t = {v in U_t | Pre(v) subset of I_t}, updated in O(changes x dependents)."""

    def __init__(self, prerequisites: Mapping[str, Iterable[str]]) -> None:
        self.prerequisites = {cid: tuple(pre) for cid, pre in prerequisites.items()}
        self.dependents: dict[str, list[str]] = {cid: [] for cid in self.prerequisites}
        for cid, pre in self.prerequisites.items():
            for p in pre:
                self.dependents[p].append(cid)
        self.missing = {cid: len(pre) for cid, pre in self.prerequisites.items()}
        self.known = frozenset(self.prerequisites)
        self.installed: set[str] = set()
        self.members: set[str] = {cid for cid, n in self.missing.items() if n == 0}
        self.held: frozenset[str] = frozenset()

    @classmethod
    def from_design(cls, design: Design) -> Frontier:
        """A frontier over the design's components with nothing installed yet."""
        return cls(prerequisites_of(design))

    def update(self, installed: Iterable[str], held: Iterable[str] = ()) -> FrontierDelta:
        """Bring T_t up to date with the full installed set I_t; return what changed.

        ``held``: members kept out of T_t although admissible (a misplaced board lies in
        their place: the crew sets it right, no robot builds there).
        """
        now = installed if isinstance(installed, (set, frozenset)) else set(installed)
        installs = now - self.installed
        removals = self.installed - now
        held_now = frozenset(held) & self.known
        if not (installs or removals) and held_now == self.held:
            return NO_CHANGE
        if not installs <= self.known:
            raise KeyError(f"unknown component id(s): {sorted(installs - self.known)[:5]}")
        before = self.snapshot()
        self.apply(installs, removals)
        self.held = held_now
        after = self.snapshot()
        return FrontierDelta(frozenset(after - before), frozenset(before - after))

    def apply(self, installs: Iterable[str], removals: Iterable[str]) -> FrontierDelta:
        """Apply component changes directly (installs and removals since the last update)."""
        before = set(self.members)
        for cid in installs:
            if cid in self.installed:
                continue
            self.installed.add(cid)
            self.members.discard(cid)
            for dep in self.dependents[cid]:
                self.missing[dep] -= 1
                if self.missing[dep] == 0 and dep not in self.installed:
                    self.members.add(dep)
        for cid in removals:
            if cid not in self.installed:
                continue
            self.installed.discard(cid)
            if self.missing[cid] == 0:
                self.members.add(cid)
            for dep in self.dependents[cid]:
                self.missing[dep] += 1
                self.members.discard(dep)
        return FrontierDelta(frozenset(self.members - before), frozenset(before - self.members))

    def snapshot(self) -> frozenset[str]:
        """T_t as an immutable set (held members left out)."""
        return frozenset(self.members - self.held)


def frontier_from_scratch(
    prerequisites: Mapping[str, Iterable[str]], installed: Iterable[str]
) -> frozenset[str]:
    """Eq. 1 evaluated directly (the reference the incremental frontier is checked against)."""
    done = set(installed)
    return frozenset(
        cid for cid, pre in prerequisites.items() if cid not in done and set(pre) <= done
    )


def critical_path_lengths(prerequisites: Mapping[str, Iterable[str]]) -> dict[str, int]:
    """For each component, the number of tasks on the longest dependent chain it starts."""
    dependents: dict[str, list[str]] = {cid: [] for cid in prerequisites}
    for cid, pre in prerequisites.items():
        for p in pre:
            dependents[p].append(cid)
    length: dict[str, int] = {}
    visiting: set[str] = set()
    for root in prerequisites:
        if root in length:
            continue
        stack: list[tuple[str, bool]] = [(root, False)]
        while stack:
            cid, expanded = stack.pop()
            if cid in length:
                continue
            if expanded:
                visiting.discard(cid)
                length[cid] = 1 + max((length[d] for d in dependents[cid]), default=0)
                continue
            if cid in visiting:
                raise ValueError(f"prerequisite cycle through {cid!r}")
            visiting.add(cid)
            stack.append((cid, True))
            stack.extend((d, False) for d in dependents[cid] if d not in length)
    return length
