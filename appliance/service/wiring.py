"""Builds the loop's stages from the configuration with the real modules of each subsystem.

Camera (`open_camera`), perception (`perceive`), the agent chain + `synthesize` + temporal
fusion, `detect_event`, the `Planner`, the `Executor` over the configured cobot drivers, and,
with the sim camera, the simulated world (what robots and crew have built) and crew.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from appliance.design.model import Design
from appliance.service.estimator import PipelineEstimator
from appliance.service.parts import BackgroundCamera, connect_later, open_cobot, wait_all
from appliance.service.ports import Services
from appliance.service.preload import Preloading
from appliance.service.simworld import ExecutionAdapter, SimWorld

log = logging.getLogger(__name__)

#: cycles a robot-reported install may take to show up in perception before it is "unexplained"
PERCEPTION_GRACE_CYCLES = 3


def _chain(config: Any) -> Any:
    from appliance.agents.base import AgentChain, BackendUnavailableError, create_backend

    backends = []
    for settings in config.agents.chain:
        try:
            backend = create_backend(settings)
            backends.append(Preloading(backend) if hasattr(backend, "load") else backend)
        except (BackendUnavailableError, ImportError, OSError) as exc:
            log.error("agent back-end %s unavailable at start: %s", settings.type, exc)
    if not backends:
        from appliance.agents.settings import GeometricSettings

        backends.append(create_backend(GeometricSettings()))
    return AgentChain(backends, invalid_retries=config.agents.invalid_retries)


def build_services(config: Any, design: Design, base: Path) -> Services:
    """The stages for one design version, as the configuration names them."""
    from appliance.camera import open_camera
    from appliance.execution.executor import Executor
    from appliance.execution.liveness import Reconnector
    from appliance.execution.people import PeopleTracker
    from appliance.execution.targets import build_targets
    from appliance.execution.workspace import Workspace
    from appliance.planning.frontier import frontier_from_scratch, prerequisites_of
    from appliance.planning.planner import Planner
    from appliance.state.events import DetectEvent, detect_event
    from appliance.workcell import load_workcell

    workcell = load_workcell(config.workcell)
    sim = config.camera.type == "sim"
    world = SimWorld(design, config.service.sim_crew) if sim else None
    clock = world.clock if world is not None else None
    drivers: dict[str, Any] = {}
    parts: dict[str, Any] = {}
    for robot in config.team.robots:
        driver = open_cobot(robot, config.execution, clock=clock)
        parts[robot.name] = connect_later(robot.name, driver)  # a missing bus is retried
        drivers[robot.name] = driver
    wait_all(parts)  # connected robots are ready for the first cycle
    targets = build_targets(design, config.team, config.execution, workcell)
    workspace = Workspace(targets)  # each robot's own reach and swept regions
    people = PeopleTracker({c.component_id: c.geometry.bounding_box for c in design.components},
                           config.execution.people.hold_cycles, config.execution.people.enabled,
                           sweep=workspace.sweep)
    executor = ExecutionAdapter(
        Executor(drivers, design, targets, liveness=config.execution.liveness), drivers, world, people)
    separation = config.execution.safety.separation
    if separation.enabled:
        import time

        from appliance.execution.safety.ssm import SeparationGuard, SeparationMonitor, arm_polylines

        bases = {r.name: targets.base(r.name).pose for r in config.team.robots}
        executor.guard = SeparationGuard(
            SeparationMonitor(separation, time.monotonic), executor.executor.safety,
            lambda: arm_polylines(drivers, bases), time.perf_counter)
    if any(config.execution.driver_of(r.name) != "virtual" for r in config.team.robots):
        executor.reconnector = Reconnector(drivers, config.execution.liveness.retry_after).start()

    def make_camera() -> Any:
        installed = world.built_now if world is not None else None
        camera = open_camera(config.camera, design=design, installed_source=installed,
                             workcell=workcell)
        camera.open()
        return camera

    chain = _chain(config)
    for backend in chain.backends:
        if isinstance(backend, Preloading):
            parts[f"model:{backend.name}"] = backend  # checksum and load progress on /health
    estimator = PipelineEstimator(design, config, chain)
    from appliance.service.calibration import CalibrationKeeper

    keeper = CalibrationKeeper(workcell, design, config.perception.calibration)
    estimator.pose = keeper  # every frame's pose solved on the box
    planner = Planner(design, config.team, workspace=workspace)
    prerequisites = prerequisites_of(design)
    all_ids = set(design.ids())

    def detect(prev_u: set[str], u: set[str], plan: Any, confirmed: set[str]) -> Any:
        expected, failures = executor.take_reports(all_ids - u, PERCEPTION_GRACE_CYCLES)
        planned = getattr(plan, "assignments", None) or {}
        event = detect_event(prev_u, u, expected, failures, planned)
        if event is None and confirmed:
            installed = all_ids - u
            event = DetectEvent(human_installs=frozenset(confirmed & installed),
                                human_removals=frozenset(confirmed & u))
        return event

    def frontier(installed: set[str]) -> list[str]:
        return sorted(frontier_from_scratch(prerequisites, installed))

    def calibrate(frame: Any) -> tuple[list[list[float]], float]:
        from appliance.perception.calibration import calibrate as run_calibration

        result = run_calibration(frame, workcell, config.perception.calibration)
        keeper.adopt_request(result)
        return result.T_camera_design.tolist(), float(result.error_in)

    services = Services(
        design=design, camera=BackgroundCamera(make_camera), estimator=estimator, planner=planner,
        executor=executor, detect_event=detect, frontier=frontier, calibrate=calibrate,
        before_cycle=world.before_cycle if world is not None else None,
        reopen_camera=lambda: BackgroundCamera(make_camera, first_wait_s=0.0, announce=False),
        restore=world.restore if world is not None else None,
        extra={"chain": chain, "world": world, "parts": parts, "pose": keeper},
    )
    if world is not None:
        world.executor = executor
    return services
