"""What the service loop needs from the other subsystems, as small protocols.

`appliance/service/wiring.py` adapts the real modules (camera, perception, agents, fusion,
event detection, planner, executor) to these; tests can run the loop on any implementation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from appliance.camera.frame import Frame
from appliance.design.model import Design
from appliance.state.model import StateResult


class FrameSource(Protocol):
    """A camera: `read()` raises an error when no frame can be had."""

    def read(self, timeout_s: float = 2.0) -> Frame: ...

    def close(self) -> None: ...


@dataclass
class Estimate:
    """One cycle's verified state and how it was obtained."""

    state: StateResult
    backend: str | None = None  # the agent back-end that answered (None = state reused)
    agents_asked: bool = False  # the agent chain ran this cycle
    timings_ms: dict[str, float] = field(default_factory=dict)
    fallback: str | None = None  # why the first back-end was not used, if it was not
    calibration_ok: bool = True
    #: what the pose keeper reports this cycle (appliance.service.calibration.Note)
    notes: list[Any] = field(default_factory=list)
    people: list[list[float]] | None = None  # boxes of people / arms over the frame (in; None = unknown)
    lumber: Any = None  # appliance.state.lumber.LumberCheck of this frame (None: not checked)


class StateEstimator(Protocol):
    """Frame -> verified, temporally fused state; asks the agents only when evidence changed."""

    def estimate(self, frame: Frame) -> Estimate: ...


class PlanSource(Protocol):
    """The planner: the next plan from the installed set and the event flag."""

    model: Any  # appliance.planning.actions.ActionModel (units of the `working=` hint)

    def update(self, installed: set[str], event: Any, *, occupancy: Any = (),
               unavailable: Any = (), held: Any = (), working: Any = None) -> Any: ...


class Execution(Protocol):
    """The behaviour-tree executor over the cobot drivers."""

    def update(self, plan: Any) -> None: ...

    def tick(self) -> None: ...

    def snapshot(self) -> dict[str, Any]: ...

    def stop(self) -> None: ...


@dataclass
class Services:
    """The stages the loop runs, built from the configuration (or by a test)."""

    design: Design
    camera: FrameSource
    estimator: StateEstimator
    planner: PlanSource
    executor: Execution
    #: detect_event(previous U, U, previous plan, ids the crew confirmed this cycle) -> event
    #: or None; a confirmation counts as a human event (it triggers replanning)
    detect_event: Callable[[set[str], set[str], Any, set[str]], Any]
    #: the frontier T_t from the installed set
    frontier: Callable[[set[str]], list[str]]
    #: calibrate(frame) -> (T_camera_design, error_in); None when not supported
    calibrate: Callable[[Frame], tuple[list[list[float]], float]] | None = None
    #: called once per cycle before the camera is read (the simulated crew, the sim world)
    before_cycle: Callable[[int], None] | None = None
    #: (re)open the camera after it failed
    reopen_camera: Callable[[], FrameSource] | None = None
    #: after a restart, the installed set the store resumed (the simulator rebuilds its table)
    restore: Callable[[set[str]], None] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def close(self) -> None:
        """Stop the robots and release the camera."""
        self.executor.stop()
        self.camera.close()
