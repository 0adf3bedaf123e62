"""Safety benchmarks (simulator-based: upper bounds of the box's share, not a site's figures).

- Partner halt after a co-lift fault: two CANopen drivers with their CiA 402 twins (python-can
  virtual bus, in-process), both moving while carrying a member; one twin faults (EMCY, FAULT
  state). Timed: from the moment the box sees the fault (the driver's status change, on its
  own watcher thread) to the partner's hold command (SafetyMonitor.halt_latencies).
- Person inside the minimum distance to the stop command: the separation guard handed a frame
  whose person box lies inside the minimum distance of a co-lift's robot; timed from the hand-
  over to the last hold command of the coalition. Add one camera frame (0.5 s at the loop's
  2 Hz) for the site's person-to-stop bound; the robot's own stopping time comes on top.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from appliance.execution.driver import Motion, RobotMode
from appliance.execution.poses import INCH_M, TOOL_DOWN, Pose

FRAME_S = 0.5
logging.getLogger("appliance.execution.safety.monitor").setLevel(logging.ERROR)  # holds are the point here


def _pct(samples: list[float]) -> tuple[float, float]:
    a = np.array(samples) * 1000
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def partner_halt(n: int = 40) -> None:
    from appliance.execution.safety.monitor import SafetyMonitor
    from tests.drivers.canopen_rig import CanopenRig, wait_for

    rig = CanopenRig(("a", "b"), heartbeat_ms=100, speed_mps=0.05)
    monitor = SafetyMonitor(rig.drivers)
    far = Pose(0.5, 0.3, 0.3, TOOL_DOWN, frame="r")
    near = Pose(0.5, -0.3, 0.3, TOOL_DOWN, frame="r")
    try:
        for i in range(n):
            monitor.carry({"member": frozenset({"a", "b"})})
            for d in rig.drivers.values():
                d.start(Motion("move", "member", far if i % 2 else near))
            wait_for(lambda: all(t.moving for t in rig.twins.values()), 2.0)
            count = len(monitor.halt_latencies)
            rig.twins["b"].inject("fault")
            wait_for(lambda c=count: len(monitor.halt_latencies) > c, 2.0)
            monitor.carry({})
            wait_for(lambda: rig.drivers["b"].status().mode is RobotMode.FAULT, 1.0)
            wait_for(lambda: _ack(monitor, "b", "reset_fault"), 2.0)
            wait_for(lambda: _cleared(monitor, rig.drivers), 3.0)  # the crew took the member
        p50, p99 = _pct(monitor.halt_latencies)
        print(f"partner halt after a co-lift fault (box sees it -> hold command, CANopen twins): "
              f"p50 {p50:.2f} ms, p99 {p99:.2f} ms over {len(monitor.halt_latencies)} faults "
              f"(target < 100 ms; simulator: an upper bound of the box's share)")
    finally:
        rig.close()


def _cleared(monitor, drivers) -> bool:  # type: ignore[no-untyped-def]
    monitor.clear(set(drivers), "bench", "member_taken")
    time.sleep(0.05)  # status events of the reset still on their way
    return all(d.status().available and not d.held for d in drivers.values())


def _ack(monitor, robot: str, action: str) -> bool:  # type: ignore[no-untyped-def]
    from appliance.execution.safety.monitor import AcknowledgeRefused

    try:
        monitor.acknowledge(robot, action, "bench")
        return True
    except AcknowledgeRefused:
        return False


def person_to_stop(n: int = 400) -> None:
    from appliance.execution.safety.monitor import SafetyMonitor
    from appliance.execution.safety.settings import SeparationSettings
    from appliance.execution.safety.ssm import SeparationGuard, SeparationMonitor, arm_polylines
    from appliance.execution.settings import ActionDurations
    from appliance.execution.virtual import VirtualCobot

    now = [0.0]
    robots = {r: VirtualCobot(r, ActionDurations(move=3600.0), clock=lambda: now[0])
              for r in ("cobot_1", "cobot_2")}
    bases = {"cobot_1": Pose(0.5, 0.0, 0.0), "cobot_2": Pose(3.0, 0.0, 0.0)}
    for r in robots.values():
        r.connect()
        r.pose = Pose(0.4, 0.0, 0.3, frame=r.name)
    safety = SafetyMonitor(robots)
    safety.carry({"member": frozenset(robots)})
    settings = SeparationSettings(resume_clear_s=0.0)
    guard = SeparationGuard(SeparationMonitor(settings, lambda: now[0]), safety,
                            lambda: arm_polylines(robots, bases), time.perf_counter)
    inside = [[v / INCH_M for v in (1.0, 0.2, 1.2, 0.4)]]  # 0.3 m from cobot_1's tool
    clutter = [[v / INCH_M for v in (x, 2.5, x + 0.2, 2.7)] for x in np.linspace(0, 3, 12)]
    for _ in range(n):
        for r in robots.values():
            r.start(Motion("move", "member", Pose(0.2, 0.3, 0.3, frame=r.name)))
        now[0] += FRAME_S
        guard.frame(inside + clutter)
        now[0] += FRAME_S
        guard.frame(clutter)  # clear again (resume_clear_s = 0 here)
    p50, p99 = _pct(guard.stop_latencies)
    print(f"person inside the minimum distance -> stop command (frame hand-over to the "
          f"coalition's holds): p50 {p50:.3f} ms, p99 {p99:.3f} ms over {len(guard.stop_latencies)} "
          f"frames; with one camera frame ({FRAME_S * 1000:.0f} ms at 2 Hz): p99 "
          f"{FRAME_S * 1000 + p99:.1f} ms (target one frame + 50 ms = {FRAME_S * 1000 + 50:.0f} ms; "
          "simulator figures: upper bounds of the box's share, the robot's stopping time not included)")
    print(f"separation distances at the defaults: protective {settings.separation_m:.2f} m, "
          f"minimum {settings.minimum_m:.2f} m (ISO/TS 15066 formula 1, docs/safety.md)")


def main() -> None:
    partner_halt()
    person_to_stop()


if __name__ == "__main__":
    main()
