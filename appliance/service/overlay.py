"""Crew confirmations over perception: a confirmation wins until perception contradicts it
for `contradict_cycles` consecutive cycles; then perception wins and a person is asked to look.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from appliance.state.store import Confirmation


@dataclass
class OverlayResult:
    """The installed set after confirmations, and what changed about the confirmations."""

    installed: set[str]
    applied: list[Confirmation] = field(default_factory=list)  # first cycle they count
    contradicted: list[Confirmation] = field(default_factory=list)  # perception won


class ConfirmationOverlay:
    """Holds the active confirmations and how long perception has disagreed with each."""

    def __init__(self, contradict_cycles: int = 5) -> None:
        self.contradict_cycles = contradict_cycles
        self.active: dict[str, Confirmation] = {}
        self.disagree: dict[str, int] = {}
        self._new: list[Confirmation] = []

    def add(self, confirmation: Confirmation, fresh: bool = True) -> None:
        """A stored confirmation; it supersedes any earlier one for the same component."""
        self.active[confirmation.component_id] = confirmation
        self.disagree[confirmation.component_id] = 0
        if fresh:
            self._new.append(confirmation)

    def drop_unknown(self, ids: set[str]) -> list[Confirmation]:
        """Forget confirmations for components a new design no longer has."""
        gone = [c for cid, c in self.active.items() if cid not in ids]
        for c in gone:
            self.active.pop(c.component_id, None)
            self.disagree.pop(c.component_id, None)
        return gone

    def apply(self, perceived: set[str], observed: bool = True) -> OverlayResult:
        """Overlay the confirmations on the perceived installed set.

        `observed` is False when this cycle had no fresh observation (camera down): then
        perception cannot contradict anything.
        """
        installed = set(perceived)
        result = OverlayResult(installed=installed, applied=self._new)
        self._new = []
        for cid, conf in list(self.active.items()):
            says_installed = conf.action == "installed"
            agrees = (cid in perceived) == says_installed
            if observed:
                self.disagree[cid] = 0 if agrees else self.disagree.get(cid, 0) + 1
            if self.disagree.get(cid, 0) >= self.contradict_cycles:
                result.contradicted.append(conf)
                self.active.pop(cid)
                self.disagree.pop(cid, None)
                continue
            if says_installed:
                installed.add(cid)
            else:
                installed.discard(cid)
        return result
