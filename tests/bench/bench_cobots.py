"""Cobot benchmarks: CANopen set-point to target reached on the drive twin, arm IK per target; executor tick.

Set-point to target reached: the box sends each axis of a gantry its profile and target (607Ah,
controlword bit 4), waits for every set-point acknowledge (statusword bit 12), clears bit 4 and
waits for target reached (bit 10) on all four, for a 1 mm move. The bus is the socketcand bridge on
127.0.0.1 in its own process, the drives a twin process (not pinned: they stand for the bus and the
drives); figures on the twin are upper bounds for a site. IK: ikpy on a six-joint arm per target,
seeded from the last solution, as the driver plans a motion. Executor tick: three virtual
cobots working through a generated job of 1,000 members, the plan updated as they finish;
only `Executor.tick()` is timed.
"""

from __future__ import annotations

import time

import numpy as np

from appliance.execution.driver import Motion, MotionState
from appliance.execution.poses import TOOL_DOWN, Pose


def _pct(samples: list[float]) -> tuple[float, float]:
    a = np.array(samples) * 1000
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def canopen_setpoint_to_reached(n: int = 200) -> None:
    """Set-point -> target reached on every axis of a gantry, its drive twin another process."""
    import os
    import socket

    from appliance.execution.canopen_robots import default_gantry
    from appliance.execution.settings import CanopenSettings
    from drivers.cobots.canopen.driver import CanopenCobot
    from drivers.cobots.canopen.twins import ensure_drive_twin, stop_twins

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    settings = CanopenSettings(interface="socketcand", port=port)  # the site defaults
    gantry = default_gantry(10)
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if affinity is not None:  # the bus and the drives are other machines: not on our core
        os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    ensure_drive_twin(settings, "bench", gantry)
    if affinity is not None:
        os.sched_setaffinity(0, affinity)
    driver = CanopenCobot("bench", gantry, settings)
    try:
        driver.connect(20.0)
        driver.acknowledge("enable", "bench")
        targets = [Pose(0.5, 0.0, 0.3, TOOL_DOWN, frame="bench"), Pose(0.5, 0.001, 0.3, TOOL_DOWN, frame="bench")]
        latencies, moves = [], []
        for i in range(n):
            t = time.perf_counter()
            handle = driver.start(Motion("move", "bench", targets[i % 2]))
            while driver.poll(handle).state is MotionState.RUNNING:
                time.sleep(0.0005)  # poll as a loop does; a spin would starve the receiver
            assert driver.poll(handle).state is MotionState.SUCCEEDED, driver.poll(handle)
            moves.append(time.perf_counter() - t)
            latencies += driver.runs[handle].latencies
    finally:
        driver.close()
        stop_twins(settings)
    p50, p99 = _pct(latencies)
    print(f"canopen_setpoint_to_target_reached_1mm_p50: {p50:.1f} ms, p99 {p99:.1f} ms (4 axes, PP handshake "
          f"bit 4 -> bit 12 -> bit 10 on all, includes the 1 mm profile's own ~{1000 * _move_s(gantry):.0f} ms; "
          "twin on loopback, an upper bound for a site)")
    p50, p99 = _pct(moves)
    print(f"canopen_start_to_succeeded_p50: {p50:.1f} ms, p99 {p99:.1f} ms (start() -> poll() SUCCEEDED)")


def _move_s(gantry: object) -> float:
    from drivers.cobots.canopen.axis import profile_time

    y = gantry.axes["y"]  # type: ignore[attr-defined]
    return profile_time(1.0, y.velocity, y.acceleration, y.deceleration or y.acceleration)


def arm_ik_planning(n: int = 200) -> None:
    """IK (ikpy) per target for a six-joint arm: planning time before any set-point goes out."""
    import math
    import random

    from drivers.cobots.canopen.kinematics import ArmKinematics
    from tests.drivers.canopen_rig import ur5e_arm

    kin = ArmKinematics(ur5e_arm())
    rng = random.Random(0)
    seed = kin.solve(Pose(0.45, -0.12, 0.30, TOOL_DOWN, 0.0, 0.0))
    times, refused = [], 0
    for _ in range(n):
        target = Pose(rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.15, 0.45), TOOL_DOWN, 0.0,
                      math.radians(rng.uniform(-90, 90)))
        t = time.perf_counter()
        try:
            seed = kin.solve(target, seed)
        except ValueError:
            refused += 1
        times.append(time.perf_counter() - t)
    p50, p99 = _pct(times)
    print(f"arm_ik_planning_per_target_p50: {p50:.1f} ms, p99 {p99:.1f} ms (ikpy, UR5e-sized DH arm, {n} "
          f"targets tool-down, {refused} refused as unreachable within 1 mm / 0.5 deg)")


def executor_tick(components: int = 1000, robots: int = 3) -> None:
    """Mean and p99 of one Executor.tick() with a full job in the plan."""
    from appliance.execution.executor import Executor
    from appliance.execution.virtual import VirtualCobot
    from appliance.planning.planner import Planner
    from appliance.planning.settings import load_team
    from appliance.sim.scenarios import generated_job

    design = generated_job(components, seed=0)
    team = load_team("scalable")
    assert len(team.robots) == robots
    clock = [0.0]
    drivers = {r.name: VirtualCobot(r.name, clock=lambda: clock[0]) for r in team.robots}
    executor = Executor(drivers, design)
    planner = Planner(design, team)
    installed: set[str] = set()
    ticks: list[float] = []
    cpu: list[float] = []
    max_tasks = 0
    for _ in range(3 * components):
        if len(installed) == components:
            break
        executor.update(planner.update(installed))
        t, c = time.perf_counter(), time.thread_time()
        report = executor.tick()
        max_tasks = max(max_tasks, len(executor.tasks))
        ticks.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
        installed |= {c.component_id for c in report.completed}
        clock[0] += 1
    name = f"executor_tick_{robots}_robots_{components}_components"
    wall = np.array(ticks) * 1000
    print(f"{name}_mean: {wall.mean():.3f} ms (target <= 1 ms)")
    print(f"{name}_cpu_mean: {np.mean(cpu) * 1000:.3f} ms (thread CPU time; target <= 1 ms)")
    print(f"{name}_p50: {np.percentile(wall, 50):.3f} ms, p99 {np.percentile(wall, 99):.3f} ms "
          f"({len(ticks)} ticks, {len(installed)} installed, up to {max_tasks} tasks in the trees)")


def main() -> None:
    """Print the cobot figures."""
    canopen_setpoint_to_reached()
    arm_ik_planning()
    executor_tick()


if __name__ == "__main__":
    from tests.bench.run_all import pin_one_core

    pin_one_core()
    main()
