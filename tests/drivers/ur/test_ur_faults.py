"""Faults a UR cell sees, with ur-rtde against an emulator process: the robot itself must stop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from appliance.execution.driver import (
    CobotLostError,
    CobotProtectiveStopError,
    Motion,
    MotionState,
    RobotMode,
)
from appliance.execution.poses import Pose
from tests.drivers.ur.rig import FAST, REPO, EmulatorProcess, URRig, wait_for

pytest.importorskip("rtde_control")

# 0.9 m away from the emulator's home TCP: a moveJ of about a second at FAST speeds.
FAR = Pose(-0.3, -0.6, 0.4, 3.14159, 0.0, 0.0, frame="r")

BOX = """
import sys, time
from appliance.execution.driver import Motion
from appliance.execution.poses import Pose
from appliance.execution.settings import URSettings
from drivers.cobots.ur.driver import URCobot
d = URCobot("r", sys.argv[1], URSettings(speed_j=0.3, watchdog_hz=4.0))
d.connect()
d.start(Motion("move", "stud_1", Pose(-0.3, -0.6, 0.4, 3.14159, 0.0, 0.0, frame="r")))
print("moving", flush=True)
time.sleep(60)
"""


@pytest.fixture
def rig(emulator: EmulatorProcess) -> Iterator[URRig]:
    emulator("reset")
    r = URRig(emulator)
    yield r
    r.driver.close()
    emulator("reset")


def _link_processes(host: str) -> list[int]:
    """Pids of ur-rtde link processes (drivers.cobots.ur.linkproc) talking to `host`."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            args = cmdline.read_bytes().split(b"\0")
        except OSError:
            continue
        if b"drivers.cobots.ur.linkproc" in args and host.encode() in args:
            pids.append(int(cmdline.parent.name))
    return pids


def _events(emu: EmulatorProcess) -> list[str]:
    return [f"{e['what']} {e['detail']}" for e in emu("state")["events"]]


def test_box_sigkilled_mid_motion_and_the_controller_stops_the_arm(emulator: EmulatorProcess) -> None:
    emulator("reset")
    box = subprocess.Popen([sys.executable, "-c", BOX, emulator.host], cwd=REPO,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert box.stdout is not None and box.stdout.readline().strip() == "moving"
        assert wait_for(lambda: emulator("state")["moving"], 3.0)
        os.kill(box.pid, signal.SIGKILL)
        box.wait(timeout=5)
        # the box's ur-rtde process stops the arm and leaves; the watchdog (4 Hz in this box)
        # stops the program too (alone, it would stop the arm a period later)
        assert wait_for(lambda: not emulator("state")["moving"], 1.0)
        assert wait_for(lambda: emulator("state")["runtime_state"] == "STOPPED", 1.0)
        assert any(e.startswith("watchdog input_int_register_0 not updated") for e in _events(emulator))
        assert wait_for(lambda: not _link_processes(emulator.host), 3.0)  # no orphan holds the RTDE inputs
    finally:
        box.kill()
        box.wait()


def test_a_dropped_link_reads_lost_and_the_controller_stops_the_arm(rig: URRig) -> None:
    handle = rig.driver.start(Motion("move", "stud_1", FAR))
    assert rig.wait_for(rig.peer_moving, 3.0)
    rig.emu("drop 1.0")
    assert rig.wait_for(lambda: rig.driver.status().mode is RobotMode.LOST, 2.5 * rig.heartbeat_s)
    assert isinstance(rig.driver.poll(handle).error, CobotLostError)
    assert rig.wait_for(lambda: not rig.peer_moving(), 2.0)
    assert any("watchdog" in e for e in _events(rig.emu))
    # the link comes back: a reset reconnects and the robot takes work again
    assert rig.wait_for(lambda: _reset_ok(rig), 6.0), LAST_RESET_ERROR
    again = rig.driver.start(Motion("move", "stud_1", FAR.raised(0.05)))
    assert rig.wait_for(lambda: rig.driver.poll(again).state is not MotionState.RUNNING, 4.0)
    assert rig.driver.poll(again).state is MotionState.SUCCEEDED


LAST_RESET_ERROR: list[BaseException] = []


def _reset_ok(rig: URRig) -> bool:
    try:
        rig.driver.reset()
    except Exception as exc:  # noqa: BLE001 - any CobotError: not cleared yet, try again
        LAST_RESET_ERROR[:] = [exc]
        return False
    return rig.driver.status().available


def test_protective_stop_unlocks_only_after_the_controllers_delay(rig: URRig) -> None:
    handle = rig.driver.start(Motion("move", "stud_1", FAR))
    assert rig.wait_for(rig.peer_moving, 3.0)
    rig.emu("protective_stop")
    assert rig.wait_for(lambda: rig.driver.poll(handle).state is MotionState.FAILED, 1.0)
    assert rig.wait_for(lambda: not rig.peer_moving(), 1.0)
    health = rig.driver.health()
    assert health["driver"] == "ur" and health["safety"] == "PROTECTIVE_STOP" and not health["ok"]
    with pytest.raises(CobotProtectiveStopError, match="refuses to unlock"):
        rig.driver.reset()  # UR refuses within its delay (5 s on a real arm, 1 s here)
    assert rig.wait_for(lambda: _reset_ok(rig), 5.0), (LAST_RESET_ERROR, rig.emu("state")["events"][-6:])
    assert rig.emu("state")["safety_mode"] == "NORMAL"
    assert rig.emu("state")["runtime_state"] == "PLAYING"


def test_an_emergency_stop_needs_the_operator(rig: URRig) -> None:
    rig.emu("estop")
    assert rig.wait_for(lambda: rig.driver.status().mode is RobotMode.EMERGENCY_STOP, 1.0)
    with pytest.raises(Exception, match="emergency stop"):
        rig.driver.reset()
    rig.emu("estop release")
    rig.driver.reset()  # powers the arm on again, releases the brakes, restarts the script
    assert rig.driver.status().available
    assert rig.emu("state")["robot_mode"] == "RUNNING"


def test_local_control_is_refused_with_the_reason(emulator: EmulatorProcess) -> None:
    from appliance.execution.driver import CobotCommandError
    from drivers.cobots.ur.driver import URCobot

    emulator("remote off")
    try:
        with pytest.raises(CobotCommandError, match="remote control"):
            URCobot("r", emulator.host, FAST).connect()
    finally:
        emulator("remote on")


def test_a_gripper_still_closed_at_connect_reads_as_holding(rig: URRig) -> None:
    from drivers.cobots.ur.driver import URCobot
    from tests.execution.contract import TARGET

    pick = rig.driver.start(Motion("pick", "stud_1", TARGET, 0.05))
    assert rig.wait_for(lambda: rig.driver.poll(pick).state is not MotionState.RUNNING, 5.0)
    rig.driver.close()  # the box goes (a restart): the gripper output stays high
    assert rig.emu("state")["tool_out"][0] == 1
    again = URCobot("r", rig.emu.host, FAST)
    again.connect()
    try:
        assert again.status().holding == "member"  # closed before it came: it cannot say what
    finally:
        again.close()


def test_connect_never_powers_the_arm_on_only_the_crews_acknowledgement_does(
        emulator: EmulatorProcess) -> None:
    import dashboard_client

    from appliance.execution.driver import CobotFaultError
    from drivers.cobots.ur.driver import URCobot

    dash = dashboard_client.DashboardClient(emulator.host)
    dash.connect(5000)
    dash.powerOff()  # the arm was switched off at the pendant
    dash.disconnect()
    driver = URCobot("r", emulator.host, FAST)
    try:
        with pytest.raises(CobotFaultError, match="does not power the arm on"):
            driver.connect()
        assert emulator("state")["robot_mode"] == "POWER_OFF"  # nothing was powered on
        driver.acknowledge("power_on", "crew:anna")  # the crew's PIN-checked request
        assert driver.status().available
        assert emulator("state")["robot_mode"] == "RUNNING"
    finally:
        driver.close()
        emulator("reset")
