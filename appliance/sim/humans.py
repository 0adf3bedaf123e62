"""Human policies of the planning experiment: No-Intervention, Random, Adversarial, Cooperative."""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

POLICIES = ("no_intervention", "random", "adversarial", "cooperative")


InstallFrom = Literal["admissible", "idle", "unassigned"]


class HumanSettings(BaseModel):
    """How often a policy acts, how many times at most (so every run ends), on which members."""

    model_config = ConfigDict(extra="forbid")

    rate: float = Field(0.15, ge=0, le=1, description="probability of an intervention per cycle")
    budget: int = Field(8, ge=0, le=10_000, description="most interventions in one run")
    start_after: int = Field(2, ge=0, le=10_000, description="cycles before the first one")
    install_share: float = Field(
        0.5, ge=0, le=1, description="Random policy: share of interventions that install"
    )
    install_from: InstallFrom = Field(
        "idle",
        description="which admissible members people install: any (admissible), none a robot "
        "is working on (idle), or none in the plan at all (unassigned)",
    )
    max_mass_kg: float = Field(
        30.0, gt=0, le=1000, description="people handle members up to this mass (Random, Cooperative)"
    )
    types: list[str] | None = Field(
        None, max_length=20, description="member types people handle (null = every type)"
    )

    def handles(self, mass: float, kind: str) -> bool:
        """Whether a person following this policy would pick up such a member."""
        return mass <= self.max_mass_kg and (self.types is None or kind in self.types)

    def describe(self, policy: str) -> str:
        """The policy's parameters in one line (printed with every table)."""
        if policy == "no_intervention":
            return "no_intervention: nobody touches the frame"
        who = f"members up to {self.max_mass_kg:g} kg" + (
            f" of type {', '.join(self.types)}" if self.types else " of any type"
        )
        head = f"{policy}: rate {self.rate:g}/cycle from cycle {self.start_after}, at most {self.budget} actions"
        install = {"admissible": "any admissible member", "idle": "admissible members no robot is working on",
                   "unassigned": "admissible members in no robot's plan"}[self.install_from]
        if policy == "random":
            return (f"{head}; {self.install_share:.0%} installs ({install}), "
                    f"{1 - self.install_share:.0%} removals (installed members nothing rests on); {who}")
        if policy == "adversarial":
            return (f"{head}; removes the installed member whose absence invalidates the most "
                    f"planned or admissible work (members being worked on count twice)")
        return f"{head}; installs admissible members, unassigned first, then not being worked on; {who}"


@dataclass(frozen=True)
class Intervention:
    """One discrete human action on the frame."""

    kind: Literal["install", "remove"]
    component_id: str
    t: int


class World:
    """The physical frame as the humans see it: what is installed, what each member needs."""

    def __init__(
        self,
        prerequisites: Mapping[str, Sequence[str]],
        mass: Mapping[str, float] | None = None,
        kind: Mapping[str, str] | None = None,
    ) -> None:
        self.prerequisites = {c: tuple(p) for c, p in prerequisites.items()}
        self.mass = dict(mass or {})
        self.kind = dict(kind or {})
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

    def handled(self, members: Sequence[str], settings: HumanSettings) -> list[str]:
        """The members a person with these settings would handle."""
        return [c for c in members if settings.handles(self.mass.get(c, 0.0), self.kind.get(c, ""))]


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
        """Install with probability install_share, else remove; then a random member."""
        install = self.rng.random() < self.settings.install_share
        options = self._installable(world, assigned, busy) if install else self._removable(world)
        if not options:
            return None
        return Intervention("install" if install else "remove", self.rng.choice(options), t)

    def _installable(self, world: World, assigned: Mapping[str, object], busy: Sequence[str]) -> list[str]:
        options = world.handled(world.admissible(), self.settings)
        if self.settings.install_from == "idle":
            return [c for c in options if c not in busy]
        if self.settings.install_from == "unassigned":
            return [c for c in options if c not in assigned]
        return options

    def _removable(self, world: World) -> list[str]:
        return world.handled(world.removable(), self.settings)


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
        options = world.handled(world.admissible(), self.settings)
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
