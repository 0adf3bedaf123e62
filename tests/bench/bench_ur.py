"""UR emulator command round trips on loopback, through ur-rtde itself (p50, p99).

A round trip is one RTDEControlInterface call the control script must answer: the command
id goes out in an RTDE input package, the script's "done" comes back in the output stream,
the client clears the command. The emulator runs in its own process, not pinned to the
bench's core (the controller is a computer of its own); the box side runs on one core.
"""

from __future__ import annotations

import time

import numpy as np

from tests.drivers.ur.rig import spawn_emulator


def _percentiles(samples: list[float]) -> tuple[float, float]:
    a = np.array(samples) * 1000
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _timed(call: object, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        call()  # type: ignore[operator]
        out.append(time.perf_counter() - t)
    return out


def main() -> None:
    import dashboard_client
    import rtde_control

    emu = spawn_emulator("--powered", own_cpu=True)
    try:
        for hz, target in ((500.0, 10.0), (125.0, 30.0)):
            ctrl = rtde_control.RTDEControlInterface(emu.host, hz)
            ctrl.getTCPOffset()
            p50, p99 = _percentiles(_timed(ctrl.getTCPOffset, 300))
            print(f"ur_command_round_trip_{hz:.0f}hz_p50: {p50:.2f} ms (target p99 <= {target:g} ms)")
            print(f"ur_command_round_trip_{hz:.0f}hz_p99: {p99:.2f} ms (target <= {target:g} ms)")
            pose = ctrl.getForwardKinematics()
            moves = []
            for i in range(20):
                goal = list(pose)
                goal[2] += 0.002 * (1 if i % 2 == 0 else -1)
                t = time.perf_counter()
                ctrl.moveL(goal, 0.25, 1.2, True)
                moves.append(time.perf_counter() - t)
                while ctrl.getAsyncOperationProgressEx().isAsyncOperationRunning():
                    time.sleep(0.002)
                pose = goal
            p50, p99 = _percentiles(moves)
            print(f"ur_async_movel_ack_{hz:.0f}hz_p50: {p50:.2f} ms (p99 {p99:.2f} ms)")
            ctrl.stopScript()
            ctrl.disconnect()
        dash = dashboard_client.DashboardClient(emu.host)
        dash.connect()
        p50, p99 = _percentiles(_timed(dash.robotmode, 300))
        print(f"ur_dashboard_round_trip_p50: {p50:.2f} ms (p99 {p99:.2f} ms)")
        dash.disconnect()
    finally:
        emu.close()


if __name__ == "__main__":
    main()
