"""Human policies of the planning experiment: No-Intervention, Random, Adversarial, Cooperative."""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

POLICIES = ("no_intervention", "random", "adversarial", "cooperative")


class HumanSettings(BaseModel):
    """How often a policy acts and how many times at most (so every run ends)."""

    model_config = ConfigDict(extra="forbid")

    rate: float = Field(0.15, ge=0, le=1, description="probability of an intervention per cycle")
    budget: int = Field(8, ge=0, le=10_000, description="most interventions in one run")
    start_after: int = Field(2, ge=0, le=10_000, description="cycles before the first one")
    install_share: float = Field(
        0.5, ge=0, le=1, description="Random policy: share of interventions that install"
    )


@dataclass(frozen=True)
class Intervention:
    """One discrete human action on the frame."""

    kind: Literal["install", "remove"]
    component_id: str
    t: int


class World:
    """The physical frame as the humans see it: what is installed, what each member needs."""

    def __init__(self, prerequisites: Mapping[str, Sequence[str]]) -> None:
        self.prerequisites = {c: tuple(p) for c, p in prerequisites.items()}
        self.dependents: dict[str, list[str]] = {c: [] for c in self.prerequisites}
        for cid, pre in self.prerequisites.items():
            for p in pre:
                self.dependents[p].append(cid)
        self.installed: set[str] = set()

    def admissible(self) -> list[str]:
        """Uninstalled members whose prerequisites are all in place (a person can fit them)."""
        done = self.installed
        return sorted(
            c for c, pre in self.prerequisites.items() if c not in done and all(p in done for p in pre)
        )

    def removable(self) -> list[str]:
        """Installed members nothing installed rests on (a person can take them off)."""
        done = self.installed
        return sorted(c for c in done if not any(d in done for d in self.dependents[c]))


class HumanPolicy:
    """Base policy: acts at random times within its budget; subclasses choose what to do."""

    name = "no_intervention"

    def __init__(self, settings: HumanSettings, rng: random.Random) -> None:
        self.settings = settings
        self.rng = rng
        self.used = 0

    def act(self, t: int, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> Intervention | None:
        """Maybe intervene at cycle t (assigned: planned tasks; busy: members robots work on)."""
        s = self.settings
        if self.used >= s.budget or t < s.start_after or self.rng.random() >= s.rate:
            return None
        choice = self.choose(t, world, assigned, busy)
        if choice is not None:
            self.used += 1
        return choice

    def choose(self, t: int, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> Intervention | None:
        """What to do now (None: nothing sensible)."""
        return None


class NoIntervention(HumanPolicy):
    """All state changes come from robot execution."""

    def act(self, t: int, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> Intervention | None:
        """Never intervene."""
        return None


class RandomPolicy(HumanPolicy):
    """Installs an admissible member or removes a removable one, at random times."""

    name = "random"

    def choose(self, t: int, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> Intervention | None:
        """Coin toss between installing and removing, then a random member."""
        install = self.rng.random() < self.settings.install_share
        options = world.admissible() if install else world.removable()
        if not options:
            install = not install
            options = world.admissible() if install else world.removable()
        if not options:
            return None
        return Intervention("install" if install else "remove", self.rng.choice(options), t)


class AdversarialPolicy(HumanPolicy):
    """Removes the member whose absence invalidates the most planned or admissible work."""

    name = "adversarial"

    def choose(self, t: int, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> Intervention | None:
        """The removable support with the most dependents in the frontier or the plan."""
        admissible = set(world.admissible())
        scored = []
        for cid in world.removable():
            hit = [d for d in world.dependents[cid] if d in admissible or d in assigned]
            if hit:
                scored.append((len(hit) + sum(1 for d in hit if d in busy), self.rng.random(), cid))
        if not scored:
            return None
        return Intervention("remove", max(scored)[2], t)


class CooperativePolicy(HumanPolicy):
    """Installs admissible members, preferring ones no robot is working on."""

    name = "cooperative"

    def choose(self, t: int, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> Intervention | None:
        """An admissible member: unassigned first, then assigned but not started."""
        options = world.admissible()
        free = [c for c in options if c not in assigned] or [c for c in options if c not in busy]
        if not free:
            return None
        return Intervention("install", self.rng.choice(free), t)


def make_policy(name: str, settings: HumanSettings, rng: random.Random) -> HumanPolicy:
    """The policy of that name."""
    classes: dict[str, type[HumanPolicy]] = {
        "no_intervention": NoIntervention,
        "random": RandomPolicy,
        "adversarial": AdversarialPolicy,
        "cooperative": CooperativePolicy,
    }
    if name not in classes:
        raise ValueError(f"unknown human policy {name!r}; use one of {POLICIES}")
    return classes[name](settings, rng)
