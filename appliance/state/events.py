"""Event detection E_t: compare U_t with the outcome expected from executing P_{t-1}."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

EVENT_KINDS = ("human_install", "human_removal", "robot_failure", "unexplained_change")


@dataclass(frozen=True)
class RobotFailure:
    """A task the executor reported as failed: which component, which robots, why."""

    component_id: str
    robots: tuple[str, ...]
    reason: str = ""


@dataclass(frozen=True)
class DetectEvent:
    """A state inconsistency that robot execution does not explain (E_t != None)."""

    human_installs: frozenset[str] = field(default_factory=frozenset)
    human_removals: frozenset[str] = field(default_factory=frozenset)
    robot_failures: tuple[RobotFailure, ...] = ()
    unexplained: frozenset[str] = field(default_factory=frozenset)
    cancelled: frozenset[str] = field(default_factory=frozenset)

    @property
    def kinds(self) -> list[str]:
        """The kinds of inconsistency present, in EVENT_KINDS order."""
        present = [
            bool(self.human_installs),
            bool(self.human_removals),
            bool(self.robot_failures),
            bool(self.unexplained),
        ]
        return [k for k, p in zip(EVENT_KINDS, present, strict=True) if p]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready form for the event log."""
        return {
            "kinds": self.kinds,
            "human_installs": sorted(self.human_installs),
            "human_removals": sorted(self.human_removals),
            "robot_failures": [
                {"component_id": f.component_id, "robots": list(f.robots), "reason": f.reason}
                for f in self.robot_failures
            ],
            "unexplained": sorted(self.unexplained),
            "cancelled": sorted(self.cancelled),
        }


def detect_event(
    prev_uninstalled: Iterable[str],
    uninstalled: Iterable[str],
    expected_installs: Iterable[str] = (),
    failures: Iterable[RobotFailure] = (),
    planned: Mapping[str, Any] | Iterable[str] = (),
) -> DetectEvent | None:
    """E_t from U_{t-1}, U_t and what P_{t-1}'s execution reported; None keeps the plan.

    expected_installs: components the robots reported installed since the last update.
    planned: components assigned in P_{t-1}; a human install of one cancels its task.
    """
    before = set(prev_uninstalled)
    now = set(uninstalled)
    expected = set(expected_installs)
    left = before - now
    human_installs = frozenset(left - expected)
    human_removals = frozenset(now - before)
    unexplained = frozenset(c for c in expected if c in now and c not in human_removals)
    fails = tuple(failures)
    if not (human_installs or human_removals or fails or unexplained):
        return None
    cancelled = frozenset(human_installs & set(planned))
    return DetectEvent(human_installs, human_removals, fails, unexplained, cancelled)
