"""The pose a frame is perceived with: solved on the box, never trusted from a file.

`camera.json`'s T_camera_design is at most a starting guess (contracts.md). For every frame:
1. a calibration cached for this camera is kept when the markers it saw are still where it
   put them (a cheap check around each expected marker), so a person over a corner or two
   does not stop the box;
2. otherwise the frame is calibrated from its own markers and the table plane in depth (a
   calibration from too few markers whose bound exceeds ``max_error_in`` but not
   ``degraded_error_in`` is used, and the state flagged unreliable);
3. when no calibration can be had, the best pose at hand (the cached one when its markers
   are simply hidden, else camera.json's) is checked against the depth
   (:mod:`appliance.perception.pose_check`): contradicted -> refused with the reason;
   otherwise used, and the state is marked unreliable (depth alone confirms a pose to about
   an inch at best, markers to a tenth).
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.errors import BadInputError
from appliance.perception.calibration import (
    Calibration,
    CalibrationError,
    calibrate,
    marker_layout,
    marker_shift,
    table_region,
)
from appliance.perception.pose_check import PoseCheck, check_pose, table_drift
from appliance.perception.settings import CalibrationSettings

log = logging.getLogger(__name__)

TABLE_MOVED_M = 0.012  # the bare table this far off the calibration's z = 0: recalibrate
TABLE_TILTED_MRAD = 4.0
Source = Literal["markers", "cached", "camera.json", "truth"]


class PoseRefusedError(BadInputError):
    """No marker calibration, and the given pose disagrees with the depth (the reason)."""


@dataclass
class PoseDecision:
    """The pose to perceive with, where it came from, and whether it can be relied on."""

    T: np.ndarray
    source: Source
    reliable: bool
    reason: str
    calibration: Calibration | None = None
    check: PoseCheck | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form (state.json's optional `pose` key)."""
        out: dict[str, Any] = {"source": self.source, "reliable": self.reliable,
                               "reason": self.reason}
        if self.calibration is not None:
            out["error_in"] = round(self.calibration.error_in, 4)
            out["markers"] = self.calibration.marker_ids
        if self.check is not None:
            out["check"] = self.check.to_dict()
        out["T_camera_design"] = [[round(float(v), 6) for v in row] for row in self.T]
        return out


def calibration_from_dict(data: dict[str, Any], workcell: Any) -> Calibration:
    """A stored calibration (Calibration.to_dict form) against this workcell's layout."""
    name, layout = marker_layout(workcell)
    return Calibration(np.asarray(data["T_camera_design"], float), float(data["error_px"]),
                       float(data["error_in"]), [int(i) for i in data["markers"]],
                       data.get("depth_error_m"), name, float(data.get("residual_in", 0.0)),
                       layout)


class CalibrationCache:
    """The last calibration per camera (intrinsics, serial, marker layout), in memory and,
    given a folder, on disk so that one-shot commands share it."""

    def __init__(self, folder: Path | None = None) -> None:
        self.folder = folder
        self.memory: dict[str, dict[str, Any]] = {}

    @staticmethod
    def key(frame: Frame, workcell: Any) -> str:
        """What identifies one mounted camera over one marker layout."""
        cam = frame.camera
        _, layout = marker_layout(workcell)
        parts = [cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy,
                 str(getattr(cam, "serial", "") or ""),
                 sorted((k, v.round(4).tolist()) for k, v in layout.items())]
        return hashlib.sha1(json.dumps(parts).encode()).hexdigest()[:16]

    def get(self, key: str, workcell: Any) -> Calibration | None:
        """The cached calibration, or None."""
        data = self.memory.get(key)
        if data is None and self.folder is not None:
            path = self.folder / f"{key}.json"
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                data = None
        if data is None:
            return None
        try:
            return calibration_from_dict(data, workcell)
        except (KeyError, TypeError, ValueError):
            log.warning("ignoring an unreadable cached calibration %s", key)
            return None

    def put(self, key: str, cal: Calibration) -> None:
        """Remember a calibration (written atomically when the cache has a folder)."""
        data = cal.to_dict()
        self.memory[key] = data
        if self.folder is None:
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            tmp = self.folder / f"{key}.json.tmp"
            tmp.write_text(json.dumps(data) + "\n", encoding="utf-8")
            tmp.replace(self.folder / f"{key}.json")
        except OSError as exc:
            log.warning("cannot store the calibration in %s: %s", self.folder, exc)


class PoseSolver:
    """Solve every frame's pose as described in the module docstring."""

    def __init__(self, workcell: Any, settings: CalibrationSettings | None = None,
                 cache: CalibrationCache | None = None, design: Design | None = None) -> None:
        self.workcell = workcell
        self.settings = settings or CalibrationSettings()
        self.cache = cache
        self.design = design

    def table_moved(self, frame: Frame, T: np.ndarray) -> str:
        """Why the table no longer lies at T's z = 0 ("" when it does or cannot be seen)."""
        region = table_region(self.workcell, marker_layout(self.workcell)[1])
        extent = None
        if self.design is not None:
            extent = tuple(v * 0.0254 for v in self.design.extent())
        got = table_drift(frame.depth_m(), frame.camera.K(), T, region, extent)  # type: ignore[arg-type]
        if got is None:
            return ""
        offset, tilt = got
        if abs(offset) > TABLE_MOVED_M or tilt > TABLE_TILTED_MRAD:
            return f"table {offset * 100:+.1f} cm, tilted {tilt:.1f} mrad under the calibration"
        return ""

    def solve(self, frame: Frame, source_name: str | Path | None = None) -> PoseDecision:
        """The decision for one frame; PoseRefusedError (naming ``source_name``, the frame's
        camera.json) when no marker calibration can be had and the depth contradicts the pose."""
        key = CalibrationCache.key(frame, self.workcell)
        cached = self.cache.get(key, self.workcell) if self.cache is not None else None
        hidden = False
        if cached is not None:
            found, shift = marker_shift(frame, cached, margin_px=int(max(24, 4 * self.settings.moved_px)))
            in_place = shift <= self.settings.moved_px
            drift = self.table_moved(frame, cached.T_camera_design)
            if drift:
                in_place = False
                log.info("the table plane moved under the cached calibration: %s", drift)
            if found >= min(2, len(cached.marker_ids)) and in_place:
                return PoseDecision(cached.T_camera_design, "cached", True,
                                    f"{found} of its markers still where the calibration puts "
                                    f"them (median shift {shift:.2f} px)", cached)
            hidden = found == 0 or in_place  # not seen moved: a candidate if all else fails
        try:
            cal = calibrate(frame, self.workcell, self.settings,
                            max(self.settings.degraded_error_in, self.settings.max_error_in))
        except CalibrationError as exc:
            why = str(exc)
        else:
            if cal.error_in <= self.settings.max_error_in:
                if self.cache is not None:
                    self.cache.put(key, cal)
                return PoseDecision(cal.T_camera_design, "markers", True,
                                    f"calibrated from markers {cal.marker_ids}", cal)
            return PoseDecision(cal.T_camera_design, "markers", False,
                                f"calibrated from only {len(cal.marker_ids)} markers "
                                f"{cal.marker_ids}: error bound {cal.error_in:.2f} in exceeds "
                                f"{self.settings.max_error_in} in", cal)
        candidates: list[tuple[np.ndarray, Source, Calibration | None]] = []
        if cached is not None and hidden:
            candidates.append((cached.T_camera_design, "cached", cached))
        candidates.append((frame.camera.T(), "camera.json", None))
        depth, K = frame.depth_m(), frame.camera.K()
        table = table_region(self.workcell, marker_layout(self.workcell)[1])
        refusals = []
        for T, label, cal_used in candidates:
            chk = check_pose(depth, K, T, self.design, table)
            if chk.verdict == "ok":
                return PoseDecision(T, label, False, f"no calibration ({why}); the {label} pose "
                                    f"fits the depth to about an inch: {chk.reason}", cal_used,
                                    chk)
            if chk.verdict == "unverified":
                return PoseDecision(T, label, False, f"no calibration ({why}); the {label} pose "
                                    f"could not be verified: {chk.reason}", cal_used, chk)
            refusals.append(f"the {label} pose disagrees with the depth: {chk.reason}")
        raise PoseRefusedError(source_name, f"pose refused: no calibration ({why}); "
                               + "; ".join(refusals))


def default_cache_dir() -> Path:
    """Where one-shot commands keep calibrations per camera: $FRAMEWRIGHT_CACHE_DIR, else
    $XDG_CACHE_HOME/framewright, else ~/.cache/framewright."""
    import os

    own = os.environ.get("FRAMEWRIGHT_CACHE_DIR")
    if own:
        return Path(own) / "calibration"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "framewright" / "calibration"


def solve_frame_pose(frame: Frame, design: Design, config: Any, frame_dir: Path,
                     workcell_path: Path | None = None, cache: str | None = None) -> PoseDecision:
    """`framewright state`'s pose: solve it, put it into ``frame.camera``, return the decision.

    ``cache``: a folder for the per-camera calibration cache, "none" for none, None for the
    default folder. The workcell comes from ``workcell_path``, else the configuration's.
    """
    from appliance.workcell import load_workcell

    workcell = load_workcell(workcell_path or getattr(config, "workcell", None))
    folder = None if cache == "none" else Path(cache) if cache else default_cache_dir()
    solver = PoseSolver(workcell, config.perception.calibration, CalibrationCache(folder), design)
    decision = solver.solve(frame, Path(frame_dir) / "camera.json")
    frame.camera = frame.camera.model_copy(update={"T_camera_design": decision.T.tolist()})
    return decision


def mark_state(state: Any, decision: PoseDecision) -> None:
    """Record the pose decision in the state (optional keys `pose` and `unreliable`)."""
    state.pose = decision.to_dict()
    state.unreliable = not decision.reliable
