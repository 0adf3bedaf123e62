"""The service's camera pose: calibrated at start, the stored calibration re-applied after
a restart (and verified against the first frame), recalibrated whenever the markers or the
table plane move; a camera that moved raises attention (and so the LED shows it).

Every frame goes through :class:`appliance.perception.pose.PoseSolver` with this keeper's
cache; what happened is returned as notes the loop applies (:func:`apply_notes`): events,
attention raised or cleared, calibrations to store.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.errors import FramewrightError
from appliance.perception.calibration import Calibration, _region, marker_layout
from appliance.perception.pose import (
    CalibrationCache,
    PoseDecision,
    PoseRefusedError,
    PoseSolver,
    calibration_from_dict,
)
from appliance.perception.settings import CalibrationSettings
from appliance.state.eval_pose import table_error_in

log = logging.getLogger(__name__)

MOVED_KEY = "camera_moved"
POSE_KEY = "calibration"
MOVED_IN = 0.25  # a new calibration this far (RMS on the table) from the last: the camera moved


@dataclass
class Note:
    """One thing for the loop to do: an event, attention raised/cleared, a calibration stored."""

    kind: str = "calibration"
    severity: str = "info"
    message: str = ""
    raise_key: str | None = None
    clear_keys: tuple[str, ...] = ()
    store: tuple[list[list[float]], float, str] | None = None
    data: dict[str, Any] = field(default_factory=dict)


class PoseRefused(FramewrightError):
    """This frame's pose was refused; the notes say so to the crew."""

    def __init__(self, message: str, notes: list[Note]) -> None:
        super().__init__(message)
        self.notes = notes


class CalibrationKeeper:
    """Owns the pose for the service loop (see the module docstring)."""

    def __init__(self, workcell: Any, design: Design,
                 settings: CalibrationSettings | None = None) -> None:
        self.workcell = workcell
        self.cache = CalibrationCache()
        self.solver = PoseSolver(workcell, settings, self.cache, design)
        self.current: Calibration | None = None
        self.restored = False  # the current calibration came from the store, not yet verified
        self.region = _region(workcell, marker_layout(workcell)[1])
        self.last: PoseDecision | None = None
        self.flagged = False
        self.pending: list[Note] = []

    def restore(self, stored: dict[str, Any]) -> None:
        """After a restart: the stored calibration becomes the candidate for the first frame."""
        try:
            T = np.asarray(stored["T_camera_design"], float)
            data = {"T_camera_design": T.tolist(), "error_px": 0.0,
                    "error_in": float(stored.get("error_in") or 0.0),
                    "markers": [m.id for m in self.workcell.markers]}
            self.current = calibration_from_dict(data, self.workcell)
        except (KeyError, TypeError, ValueError) as exc:
            log.warning("stored calibration unusable: %s", exc)
            return
        self.restored = True
        self._remember(self.current)

    def adopt_request(self, cal: Calibration) -> None:
        """A calibration a person asked for (POST /calibrate): use it, and clear the
        camera-moved attention (someone has looked)."""
        self.current, self.restored = cal, False
        self._remember(cal)
        self.pending.append(Note(kind="", clear_keys=(MOVED_KEY, POSE_KEY)))

    def _remember(self, cal: Calibration) -> None:
        self.cache.memory.clear()
        self.cache.memory["*"] = cal.to_dict()

    def solve(self, frame: Frame) -> tuple[PoseDecision, list[Note]]:
        """This frame's pose and the notes for the loop; PoseRefusedError when refused."""
        notes, self.pending = self.pending, []
        key = CalibrationCache.key(frame, self.workcell)
        if "*" in self.cache.memory:  # one camera per service: whatever its key
            self.cache.memory[key] = self.cache.memory.pop("*")
        try:
            decision = self.solver.solve(frame, "camera")
        except PoseRefusedError as exc:
            notes.append(self._flag(f"frame refused: {exc.problem}"))
            raise PoseRefused(str(exc), notes) from None
        self.last = decision
        if decision.source == "markers" and decision.calibration is not None and decision.reliable:
            notes.append(self._adopt(decision.calibration, "auto", frame.camera.K()))
        elif decision.source == "cached" and decision.reliable and self.restored:
            self.restored = False
            notes.append(Note(message="the stored calibration fits the first frame's markers"))
        if not decision.reliable:
            notes.append(self._flag(f"pose not confirmed by the markers: {decision.reason}"))
        else:
            if self.flagged:
                notes.append(Note(message="the pose is confirmed by the markers again"))
            self.flagged = False
            notes.append(Note(kind="", clear_keys=(POSE_KEY,)))
        return decision, notes

    def _flag(self, message: str) -> Note:
        """Attention for an unconfirmed or refused pose (an event only when it starts)."""
        first = not self.flagged
        self.flagged = True
        return Note(kind="pose" if first else "", severity="attention", message=message,
                    raise_key=POSE_KEY)

    def _adopt(self, cal: Calibration, why: str, K: np.ndarray) -> Note:
        """A new calibration: compare it with the last one (a moved camera), store it."""
        previous, restored = self.current, self.restored
        self.current, self.restored = cal, False
        self._remember(cal)
        store = (cal.T_camera_design.round(6).tolist(), float(cal.error_in), why)
        if previous is None:
            return Note(message=f"calibrated from markers {cal.marker_ids}, error bound "
                        f"{cal.error_in:.2f} in", store=(store[0], store[1], "start"),
                        data={"error_in": cal.error_in}, clear_keys=(POSE_KEY,))
        moved = table_error_in(previous.T_camera_design, cal.T_camera_design, K, self.region)
        if moved > MOVED_IN and why != "request":
            what = "since the stored calibration (restart)" if restored else "since the last calibration"
            return Note(severity="attention", kind="camera_moved",
                        message=f"the camera moved {what}: {moved:.1f} in on the table; "
                        "recalibrated from the markers, check the mounting",
                        raise_key=MOVED_KEY, store=(store[0], store[1], "moved"),
                        data={"moved_in": round(moved, 3), "error_in": cal.error_in},
                        clear_keys=(POSE_KEY,))
        return Note(message=f"recalibrated from markers {cal.marker_ids} ({why}), error bound "
                    f"{cal.error_in:.2f} in", store=store, data={"error_in": cal.error_in},
                    clear_keys=(POSE_KEY,))


def apply_notes(loop: Any, notes: list[Note]) -> None:
    """Carry out the keeper's notes on the loop (events, attention, stored calibrations)."""
    for note in notes:
        for key in note.clear_keys:
            loop.health.clear_attention(key)
        if note.raise_key:
            loop.health.raise_attention(note.raise_key, note.message)
        if note.store is not None:
            T, error_in, source = note.store
            loop.store.add_calibration(T, error_in, source, loop.design_version)
        if note.message and note.kind:
            loop.event(note.kind, note.severity, note.message, note.data)


def frame_pose(keeper: CalibrationKeeper, frame: Frame) -> tuple[bool, list[Note]]:
    """Put the keeper's pose into ``frame``; (reliable, notes). PoseRefused when refused."""
    decision, notes = keeper.solve(frame)
    frame.camera = frame.camera.model_copy(update={"T_camera_design": decision.T.tolist()})
    return decision.reliable, notes
