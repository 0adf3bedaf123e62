"""The pose `eval pss` perceives each frame with, and the calibration line of its report.

``site`` (the default) is what a site gets: every frame solved on its own, from its own
markers and table depth, exactly as `framewright state` does without a cache; a frame the
box refuses is counted as refused, a frame it flags is counted as flagged. ``oracle`` uses
the simulator's true pose from truth.json (an upper bound no site has); ``file`` trusts
camera.json as it stands (what the product used to do).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from appliance.camera.frame import Frame
from appliance.errors import BadInputError
from appliance.perception.geometry import INCH, project, rays_to_plane
from appliance.perception.pose import PoseDecision, PoseSolver

PoseMode = Literal["site", "oracle", "file"]
POSE_MODES: tuple[str, ...] = ("site", "oracle", "file")
MAX_LISTED = 20


def table_error_in(T: np.ndarray, T_true: np.ndarray, K: np.ndarray,
                   region: tuple[float, float, float, float]) -> float:
    """RMS error (inches) over the table top of design points seen through T, not the truth."""
    x0, y0, x1, y1 = region
    gx, gy = np.meshgrid(np.linspace(x0, x1, 7), np.linspace(y0, y1, 4))
    pts = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    got = rays_to_plane(project(pts, K, T_true), K, T, 0.0)[:, :2]
    return float(np.sqrt(np.mean(np.sum((got - pts[:, :2]) ** 2, axis=1)))) / INCH


@dataclass
class PoseStats:
    """How the frames' poses were obtained, and how good the calibrations were."""

    mode: str = "site"
    sources: dict[str, int] = field(default_factory=dict)
    flagged: int = 0
    refused: int = 0
    bounds_in: list[float] = field(default_factory=list)
    errors_in: list[float] = field(default_factory=list)  # true error of calibrated frames
    violations: int = 0  # calibrations whose true error exceeds their bound
    degraded: int = 0  # calibrated from too few markers for the target bound (flagged)
    listed: list[dict[str, str]] = field(default_factory=list)

    def add(self, name: str, decision: PoseDecision, frame: Frame, region: tuple) -> None:
        """Count one frame's decision (and its true error when the truth has the pose)."""
        self.sources[decision.source] = self.sources.get(decision.source, 0) + 1
        if not decision.reliable:
            self.flagged += 1
            if len(self.listed) < MAX_LISTED:
                self.listed.append({"frame": name, "flagged": decision.reason[:240]})
        true = (frame.truth or {}).get("T_camera_design")
        if decision.calibration is not None and decision.source == "markers":
            self.degraded += int(not decision.reliable)
            self.bounds_in.append(decision.calibration.error_in)
            if true is not None:
                err = table_error_in(decision.T, np.asarray(true, float), frame.camera.K(), region)
                self.errors_in.append(err)
                self.violations += int(err > decision.calibration.error_in)

    def refuse(self, name: str, reason: str) -> None:
        """Count a refused frame."""
        self.refused += 1
        if len(self.listed) < MAX_LISTED:
            self.listed.append({"frame": name, "refused": reason[:240]})

    def as_dict(self) -> dict[str, Any]:
        """JSON form."""
        def stats(v: list[float]) -> dict[str, float] | None:
            return None if not v else {"median": round(float(np.median(v)), 4),
                                       "p95": round(float(np.percentile(v, 95)), 4),
                                       "max": round(float(max(v)), 4)}
        return {"mode": self.mode, "sources": self.sources, "flagged": self.flagged,
                "refused": self.refused, "degraded": self.degraded, "bound_in": stats(self.bounds_in),
                "true_error_in": stats(self.errors_in), "bound_violations": self.violations,
                "listed": self.listed}

    def lines(self, frames: int) -> list[str]:
        """The calibration line(s) of the report."""
        if self.mode != "site":
            label = ("the simulator's true pose (an upper bound: no site has it)"
                     if self.mode == "oracle" else "camera.json as it stands (not verified)")
            return [f"pose: {label}"]
        d = self.as_dict()
        cal = self.sources.get("markers", 0)
        out = [f"pose: every frame solved on its own (markers + table depth, no cache); "
               f"calibrated {cal}/{frames} ({self.degraded} from too few markers for "
               f"the target bound: used, flagged), refused {self.refused}, flagged unreliable "
               f"{self.flagged}"
               + "".join(f", {k} {v}" for k, v in sorted(self.sources.items()) if k != "markers")]
        if d["bound_in"]:
            b, e = d["bound_in"], d["true_error_in"]
            text = (f"calibration error bound median {b['median']:.3f} in, max {b['max']:.3f} in")
            if e:
                text += (f"; true error median {e['median']:.3f} in, max {e['max']:.3f} in; "
                         f"true error above the bound: {self.violations}")
            out.append(text)
        return out


def frame_pose(frame: Frame, mode: str, solver: PoseSolver, path: Path) -> PoseDecision:
    """The decision for one dataset frame in the given mode (PoseRefusedError when refused)."""
    if mode == "site":
        return solver.solve(frame, path / "camera.json")
    if mode == "oracle":
        true = (frame.truth or {}).get("T_camera_design")
        if true is None:
            raise BadInputError(path / "truth.json", "no true pose (T_camera_design) for --pose oracle")
        return PoseDecision(np.asarray(true, float), "truth", True, "oracle")
    return PoseDecision(frame.camera.T(), "camera.json", True, "camera.json trusted")
