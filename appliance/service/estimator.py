"""Frame -> verified state for the loop: perception every frame, the agents only on change.

The agent chain (a VLM back-end is slow) runs only when perception's evidence changed
since the last run; otherwise the last verified state is reused. Temporal fusion (when the
state subsystem provides it) smooths the result across frames.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from appliance.design.model import Design
from appliance.perception.model import Perception
from appliance.service.ports import Estimate
from appliance.state.model import StateResult

log = logging.getLogger(__name__)


def evidence_key(perception: Perception) -> tuple[Any, ...]:
    """What the agents' answer depends on, coarsened so that sensor noise is no change."""
    rects = tuple(sorted((round(r.center[0] / 2), round(r.center[1] / 2), round(r.size[0] / 2),
                          round(r.size[1] / 2), round(r.orientation_deg / 5) % 36)
                         for r in perception.rectangles))
    evidence = tuple(sorted((e.component_id, round(e.at_top * 5), round(e.occluded * 4),
                             round(e.no_depth * 4)) for e in perception.evidence))
    return rects, evidence


class PipelineEstimator:
    """perceive -> (if the evidence changed) synthesize with the agent chain -> fusion."""

    def __init__(self, design: Design, config: Any, chain: Any) -> None:
        self.design = design
        self.config = config
        self.chain = chain
        self.T: np.ndarray | None = None
        self.last_key: tuple[Any, ...] | None = None
        self.last_state: StateResult | None = None
        self.last_backend: str | None = None
        from appliance.perception.tracking import Tracker

        self.tracker = Tracker()
        self.fusion = self._fusion()
        self.pose: Any = None  # appliance.service.calibration.CalibrationKeeper, when wired

    def _fusion(self) -> Any:
        try:
            from appliance.state.fusion import TemporalFusion
        except ImportError:
            log.warning("no temporal fusion available; states are used frame by frame")
            return None
        return TemporalFusion(self.config.state.fusion)

    def set_calibration(self, t_camera_design: np.ndarray) -> None:
        """Use this T_camera_design for the frames from now on."""
        self.T = np.asarray(t_camera_design, dtype=float)

    def estimate(self, frame: Any) -> Estimate:
        """The verified state of one frame."""
        from appliance.perception.pipeline import perceive
        from appliance.state.synthesis import synthesize

        notes: list[Any] = []
        calibration_ok = True
        if self.pose is not None:
            from appliance.service.calibration import frame_pose

            calibration_ok, notes = frame_pose(self.pose, frame)
        elif self.T is not None:
            frame.camera = frame.camera.model_copy(update={"T_camera_design": self.T.tolist()})
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        perception = perceive(frame, self.design, settings=self.config.perception,
                              tracker=self.tracker)
        timings["perception"] = (time.perf_counter() - t0) * 1000
        key = evidence_key(perception)
        asked, fallback = False, None
        if key != self.last_key or self.last_state is None:
            t0 = time.perf_counter()
            state = synthesize(self.design, frame, perception, self.chain,
                               use_filter=self.config.agents.use_filter,
                               settings=self.config.state.reconcile)
            timings["agents"] = (time.perf_counter() - t0) * 1000
            asked = True
            first = self.chain.backends[0].name
            if state.backend and not str(state.backend).startswith(first):
                fallback = self.chain.last_errors.get(first, f"{first} not used")
            self.last_key, self.last_state, self.last_backend = key, state, state.backend
        state = self.last_state
        if self.fusion is not None:
            state = self.fusion.update(state, perception.evidence)
        from appliance.state.lumber import check_lumber

        return Estimate(state=state, backend=self.last_backend, agents_asked=asked,
                        timings_ms=timings, fallback=fallback, people=perception.people,
                        lumber=check_lumber(self.design, perception.evidence),
                        calibration_ok=calibration_ok, notes=notes)
