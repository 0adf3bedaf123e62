"""Temporal fusion: a member's state changes only on consistent evidence over frames.

Hysteresis: a member becomes installed after ``frames_to_install`` consecutive frames that
say so, and uninstalled after ``frames_to_remove`` consecutive frames that say so. A frame in
which the member's footprint is hidden (a person leaning over it, a cobot arm, no depth)
carries no vote: the last known state is kept and the run of votes is not broken. A member
the frame reports ``occluded`` stays ``occluded`` in the fused state (in neither list), with
``last_known`` set when an earlier frame decided it.
"""

from __future__ import annotations

from dataclasses import dataclass

from appliance.perception.model import ComponentEvidence
from appliance.state.model import ComponentState, StateResult
from appliance.state.settings import FusionSettings


@dataclass
class _Track:
    installed: bool
    state: ComponentState
    run: int = 0  # consecutive frames voting for the other state
    since: int = 0  # frame index of the last change


class TemporalFusion:
    """Fuses per-frame StateResults into a stable state."""

    def __init__(self, settings: FusionSettings | None = None) -> None:
        self.settings = settings or FusionSettings()
        self.tracks: dict[str, _Track] = {}
        self.frames = 0

    def reset(self) -> None:
        """Forget every member's history (e.g. a new design is in force)."""
        self.tracks.clear()
        self.frames = 0

    def _hidden(self, state: ComponentState, ev: ComponentEvidence | None) -> bool:
        """Whether this frame cannot vote on the member."""
        if state.status == "occluded":
            return True
        if ev is not None and ev.pixels > 0 and ev.occluded + ev.no_depth >= self.settings.occluded_share:
            return True
        return state.match_status == "unclear" and state.status == "uninstalled"

    def update(self, result: StateResult,
               evidence: list[ComponentEvidence] | None = None) -> StateResult:
        """Add one frame's state; return the fused state (same form, fused statuses)."""
        ev_by = {e.component_id: e for e in evidence or []}
        fused: list[ComponentState] = []
        for comp in result.components:
            cid = comp.component_id
            vote = comp.status == "installed"
            track = self.tracks.get(cid)
            if track is None and comp.status == "occluded":
                fused.append(comp)  # nothing known yet
                continue
            if track is None:
                track = self.tracks[cid] = _Track(vote, comp, 0, self.frames)
            elif self._hidden(comp, ev_by.get(cid)):
                pass  # occlusion keeps the last known state and the run of votes
            elif vote == track.installed:
                track.run = 0
                track.state = comp
            else:
                track.run += 1
                need = self.settings.frames_to_install if vote else self.settings.frames_to_remove
                if track.run >= need:
                    track.installed, track.state, track.run, track.since = vote, comp, 0, self.frames
            if comp.status == "occluded":
                fused.append(comp.model_copy(update={
                    "last_known": "installed" if track.installed else "uninstalled",
                    "reason": (f"{comp.reason}; last known {'installed' if track.installed else 'uninstalled'} "
                               f"(frame {track.since})")[:400]}))
                continue
            out = track.state
            if (out.status == "installed") != track.installed or out is not comp:
                out = out.model_copy(update={
                    "status": "installed" if track.installed else "uninstalled",
                    "reason": (f"held since frame {track.since}: {out.reason}")[:400]})
            fused.append(out)
        self.frames += 1
        installed = [c.component_id for c in fused if c.status == "installed"]
        return result.model_copy(update={
            "components": fused, "installed": installed,
            "uninstalled": [c.component_id for c in fused if c.status == "uninstalled"]})

    def installed(self) -> set[str]:
        """The fused installed set."""
        return {cid for cid, t in self.tracks.items() if t.installed}
