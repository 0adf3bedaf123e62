"""Cobot benchmarks: CANopen command round trip on loopback (p50, p99); executor tick cost.

The round trip: the box writes a set-point (RPDO2-4 target, RPDO1 controlword edge) and
waits, polling like the executor does, until the robot's statusword acknowledges that
set-point id (TPDO1). The CAN bus is the socketcand bridge on 127.0.0.1 in its own process,
the robot a CiA 402 twin in another (not pinned: they stand for the bus and the arm).
Also an SDO read of the statusword (request, answer). Executor tick: three virtual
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


def canopen_round_trip(n: int = 300) -> None:
    """Set-point -> acknowledge, and an SDO read, through processes on the loopback bridge."""
    import os
    import socket

    from appliance.execution.settings import CanopenSettings
    from drivers.cobots.canopen.driver import CanopenCobot
    from drivers.cobots.canopen.twins import ensure_twin, stop_twins

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    settings = CanopenSettings(interface="socketcand", port=port)  # the site defaults
    affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if affinity is not None:  # the bus and the robot are other machines: not on our core
        os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
    ensure_twin(settings, 1, speed_mps=50.0)
    if affinity is not None:
        os.sched_setaffinity(0, affinity)
    driver = CanopenCobot("bench", 1, settings)
    try:
        driver.connect(10.0)
        acks, targets = [], [Pose(0.5, 0.0, 0.3, TOOL_DOWN, frame="bench"),
                             Pose(0.5, 0.01, 0.3, TOOL_DOWN, frame="bench")]
        for i in range(n):
            t = time.perf_counter()
            handle = driver.start(Motion("move", "bench", targets[i % 2]))
            run = driver.motions[handle]
            while run.acked is None and run.state is MotionState.RUNNING:
                driver.poll(handle)
                time.sleep(0.0001)  # poll as a loop does; a spin would starve the receiver
            acks.append(time.perf_counter() - t)
            while driver.poll(handle).state is MotionState.RUNNING:
                time.sleep(0.0005)
        node = driver.node
        assert node is not None
        sdo = []
        for _ in range(n):
            t = time.perf_counter()
            _ = node.sdo[0x6041].raw
            sdo.append(time.perf_counter() - t)
    finally:
        driver.close()
        stop_twins(settings)
    p50, p99 = _pct(acks)
    print(f"canopen_setpoint_ack_round_trip_p50: {p50:.2f} ms (target p99 <= 10 ms)")
    print(f"canopen_setpoint_ack_round_trip_p99: {p99:.2f} ms (target <= 10 ms)")
    p50, p99 = _pct(sdo)
    print(f"canopen_sdo_read_round_trip_p50: {p50:.2f} ms (p99 {p99:.2f} ms)")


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
    canopen_round_trip()
    executor_tick()


if __name__ == "__main__":
    from tests.bench.run_all import pin_one_core

    pin_one_core()
    main()
