"""Loop stages for service tests: the real planner, executor, virtual cobots and event
detection; a camera that reports what the simulated table holds; an estimator reading it.

Perception is not what these tests are about, so the estimator takes the table's truth
(the end-to-end tests in test_run.py use the real perception path)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from appliance.camera.errors import CameraDisconnectedError
from appliance.camera.frame import CameraInfo, Frame
from appliance.config import AppConfig
from appliance.design.model import Design
from appliance.service.ports import Estimate, Services
from appliance.service.simworld import ExecutionAdapter, SimWorld
from appliance.state.model import ComponentState, StateResult


class TableCamera:
    """A tiny frame whose truth is what the world holds; can be unplugged."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self.unplugged = False
        self.reads = 0

    def read(self, timeout_s: float = 2.0) -> Frame:
        if self.unplugged:
            raise CameraDisconnectedError("USB cable pulled")
        self.reads += 1
        cam = CameraInfo(width=8, height=6, cx=4, cy=3)
        return Frame(np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.uint16), cam,
                     truth={"installed": sorted(self.world.built)})

    def close(self) -> None:
        pass


class TruthEstimator:
    """The state is the frame's truth, minus members a test hides from the camera."""

    def __init__(self, design: Design) -> None:
        self.design = design
        self.hidden: set[str] = set()
        self.calls = 0

    def estimate(self, frame: Frame) -> Estimate:
        self.calls += 1
        seen = set(frame.truth["installed"]) - self.hidden
        comps = [ComponentState(component_id=c.component_id, type=c.type,
                                bounding_box=c.geometry.bounding_box,
                                status="installed" if c.component_id in seen else "uninstalled",
                                match_status="matched_with_high_confidence"
                                if c.component_id in seen else "not_matched")
                 for c in self.design.components]
        ids = self.design.ids()
        state = StateResult(design=self.design.frame_id, installed=[c for c in ids if c in seen],
                            uninstalled=[c for c in ids if c not in seen], components=comps,
                            backend="truth")
        return Estimate(state=state, backend="truth", agents_asked=True)


def build_test_services(config: AppConfig, design: Design) -> Services:
    """Real planning and execution around the truth camera (crew off unless configured)."""
    from appliance.execution.driver import open_driver
    from appliance.execution.executor import Executor
    from appliance.execution.targets import build_targets
    from appliance.planning.frontier import frontier_from_scratch, prerequisites_of
    from appliance.planning.planner import Planner
    from appliance.state.events import DetectEvent, detect_event

    world = SimWorld(design, config.service.sim_crew)
    drivers = {r.name: open_driver(r, config.execution, clock=world.clock) for r in config.team.robots}
    with ThreadPoolExecutor(len(drivers)) as pool:  # robots connect side by side, as in the service
        list(pool.map(lambda d: d.connect(), drivers.values()))
    targets = build_targets(design, config.team, config.execution)  # each robot's base frame
    executor = ExecutionAdapter(Executor(drivers, design, targets, liveness=config.execution.liveness),
                                drivers, world)
    world.executor = executor
    ids = set(design.ids())
    prereq = prerequisites_of(design)

    def detect(prev_u: set[str], u: set[str], plan: object, confirmed: set[str]) -> object:
        expected, failures = executor.take_reports(ids - u, 3)
        event = detect_event(prev_u, u, expected, failures, getattr(plan, "assignments", {}) or {})
        if event is None and confirmed:
            event = DetectEvent(human_installs=frozenset(confirmed - u),
                                human_removals=frozenset(confirmed & u))
        return event

    camera = TableCamera(world)
    return Services(design=design, camera=camera, estimator=TruthEstimator(design),
                    planner=Planner(design, config.team), executor=executor,
                    detect_event=detect,
                    frontier=lambda inst: sorted(frontier_from_scratch(prereq, inst)),
                    before_cycle=world.before_cycle, reopen_camera=lambda: camera,
                    restore=world.restore,
                    extra={"world": world})
