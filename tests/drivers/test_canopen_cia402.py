"""CiA 402 as drives speak it: the PP handshake on the wire, units, limits, homing on the crew's
acknowledgement, descriptions in two vendors' layouts (tests/drivers/vendor_layouts.py), and a gantry and an arm doing real work.

Every robot's drives are a twin process on the loopback CAN bridge; a listener on the same bus
(a third client) records the frames independently of the box and of the twin.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from appliance.errors import ConfigError
from appliance.execution.canopen_robots import (
    ArmSettings,
    GantrySettings,
    HomingSettings,
    KinematicModel,
    default_gantry,
)
from appliance.execution.driver import (
    CobotCommandError,
    CobotConnectionError,
    CobotError,
    CobotProtectiveStopError,
    Motion,
    MotionState,
    RobotMode,
)
from appliance.execution.poses import TOOL_DOWN, Pose
from drivers.cobots.canopen.axis import profile_time
from drivers.cobots.canopen.driver import CanopenCobot
from drivers.cobots.canopen.network import BridgeBus, eds_path
from tests.drivers import vendor_layouts
from tests.drivers.canopen_rig import CanopenRig, ur5e_arm
from tests.execution.contract import TARGET

# CiA 402 bits, from the standard's tables (not imported from the driver)
CW_NEW_SETPOINT, SW_TARGET_REACHED, SW_LIMIT, SW_ACK = 0x0010, 0x0400, 0x0800, 0x1000
CW_ENABLE_OPERATION = 0x000F  # in quick stop active with 605Ah = 5..8 it is transition 16: the stop ends


def _done(rig: CanopenRig, driver: CanopenCobot, handle: int, timeout_s: float = 10.0) -> MotionState:
    assert rig.wait_for(lambda: driver.poll(handle).state is not MotionState.RUNNING, timeout_s)
    return driver.poll(handle).state


class Listener(can.Listener):
    """Frames of one node's RPDO1 (controlword) and TPDO1 (statusword), in bus order."""

    def __init__(self, port: int, node: int) -> None:
        self.node, self.frames = node, []
        self.lock = threading.Lock()
        self.bus = BridgeBus(channel="can0", host="127.0.0.1", port=port)
        self.notifier = can.Notifier(self.bus, [self], timeout=0.05)

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id in (0x200 + self.node, 0x180 + self.node) and len(msg.data) >= 2:
            with self.lock:
                kind = "cw" if msg.arbitration_id == 0x200 + self.node else "sw"
                self.frames.append((kind, int.from_bytes(msg.data[:2], "little")))

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


@pytest.fixture
def gantry() -> Iterator[CanopenRig]:
    rig = CanopenRig()
    yield rig
    rig.close()


def test_a_set_point_is_the_pp_handshake_bit_4_then_bit_12_then_bit_4_low_then_bit_10(gantry: CanopenRig) -> None:
    wire = Listener(gantry.bridge.port, 11)
    try:
        assert gantry.wait_for(lambda: bool(wire.frames), 2.0)  # the listener hears the bus
        handle = gantry.driver.start(Motion("move", "stud_1", TARGET))
        assert _done(gantry, gantry.driver, handle) is MotionState.SUCCEEDED
        gantry.twin.sync()
        assert gantry.wait_for(lambda: any(k == "sw" and v & SW_TARGET_REACHED for k, v in wire.frames[-3:]), 1.0)
    finally:
        wire.close()
    frames = wire.frames
    rise = next(i for i, (k, v) in enumerate(frames) if k == "cw" and v & CW_NEW_SETPOINT)
    ack = next(i for i, (k, v) in enumerate(frames) if i > rise and k == "sw" and v & SW_ACK)
    low = next(i for i, (k, v) in enumerate(frames) if i > ack and k == "cw" and not v & CW_NEW_SETPOINT)
    reached = next(i for i, (k, v) in enumerate(frames) if i > low and k == "sw" and v & SW_TARGET_REACHED
                   and not v & SW_ACK)
    assert rise < ack < low < reached
    assert frames[rise][1] & 0x000F == 0x000F  # enable operation held while the set-point goes
    assert not any(k == "sw" and v & SW_TARGET_REACHED for k, v in frames[ack:low])  # not reached before


def test_a_drives_quick_stop_stays_a_stop_until_the_crew_acknowledges(gantry: CanopenRig) -> None:
    """A quick stop's end sets bit 10 (halted): no arrival; no word the box sends ends the stop
    (the set-point handshake's enable-operation word would, transition 16); a drive enabled again
    from elsewhere is sent back into it; the crew's acknowledgement ends it."""
    driver, nodes = gantry.driver, gantry.nodes()
    handle = driver.start(Motion("move", "stud_1", TARGET))
    assert gantry.wait_for(gantry.peer_moving, 3.0)
    gantry.inject("protective_stop")
    assert gantry.wait_for(lambda: not gantry.peer_moving(), 3.0)  # every drive ramped down and halted
    assert _done(gantry, driver, handle, 3.0) is MotionState.FAILED
    assert isinstance(driver.poll(handle).error, CobotProtectiveStopError)
    assert gantry.wait_for(lambda: all(a.statusword & SW_TARGET_REACHED for a in driver.axes), 1.0)
    assert not any(a.reached() or a.acknowledged() for a in driver.axes)
    stops = len(gantry.twin.events)
    for axis in driver.axes:  # what a worker that missed the stop would send next
        axis.control(CW_ENABLE_OPERATION)
        axis.set_point(axis.to_drive(0.1))
    driver.halt()
    driver.set_speed(0.5)
    with pytest.raises(CobotProtectiveStopError):
        driver.start(Motion("move", "stud_1", TARGET))
    gantry.twin.sync()
    assert not [e for e in gantry.twin.events[stops:] if e["kind"] in ("state", "setpoint")]
    assert driver.status().mode is RobotMode.PROTECTIVE_STOP

    driver.axes[0].node.sdo[0x6040].raw = CW_ENABLE_OPERATION  # enabled from elsewhere (not the crew)
    assert gantry.wait_for(lambda: [e.get("state") for e in gantry.twin.events[stops:]
                                    if e["kind"] == "state" and e["node"] == nodes[0]] == ["OE", "QSA"], 2.0)
    assert driver.status().mode is RobotMode.PROTECTIVE_STOP and not gantry.peer_moving()

    driver.acknowledge("unlock_protective_stop", "test")
    assert driver.status().available
    again = driver.start(Motion("move", "stud_1", TARGET))
    assert _done(gantry, driver, again) is MotionState.SUCCEEDED


def test_targets_and_speeds_go_in_drive_increments_and_the_axes_arrive_together(gantry: CanopenRig) -> None:
    handle = gantry.driver.start(Motion("move", "stud_1", TARGET))
    assert _done(gantry, gantry.driver, handle) is MotionState.SUCCEEDED
    points = {e["node"]: e for e in gantry.twin.events if e["kind"] == "setpoint"}
    assert points[11]["target"] == 450_000 and points[12]["target"] == -120_000  # 1000 increments/mm
    assert points[13]["target"] == 300_000
    assert abs(points[14]["target"]) == 3_000  # 100 increments/degree: the tool turned 30 degrees
    times = [profile_time(abs(p["target"]), p["velocity"], p["acceleration"], p["deceleration"])
             for p in points.values()]
    assert max(times) - min(times) < 0.01 * max(times)  # scaled to arrive together
    assert points[11]["velocity"] == 1_000_000  # the slowest axis at its full 1000 mm/s


def test_set_speed_slows_the_profile_and_the_factor_group_gives_the_same_units() -> None:
    gantry = default_gantry(10)
    axes = {n: a.model_copy(update={"increments_per_unit": "factor_group"}) if n == "x" else a
            for n, a in gantry.axes.items()}
    rig = CanopenRig(robots={"r": gantry.model_copy(update={"axes": axes})})
    try:
        assert rig.driver.axes[0].increments == pytest.approx(1000.0)  # 608Fh/6091h/6092h read from the drive
        rig.driver.set_speed(0.5)
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert _done(rig, rig.driver, handle) is MotionState.SUCCEEDED
        x = next(e for e in rig.twin.events if e["kind"] == "setpoint" and e["node"] == 11)
        assert x["target"] == 450_000 and x["velocity"] == 500_000
    finally:
        rig.close()


def test_software_limits_are_written_at_set_up_and_a_target_beyond_them_is_refused_before_anything_moves(
    gantry: CanopenRig,
) -> None:
    x = gantry.driver.axes[0]
    assert (x.node.sdo[0x607D][1].raw, x.node.sdo[0x607D][2].raw) == (-8_000_000, 8_000_000)
    assert x.node.sdo[0x605A].raw == 6  # quick stop ramp, stay in quick stop active
    with pytest.raises(CobotCommandError, match=r"axis x \(node 11\) would go to 9000.0 mm, outside its "
                       r"software limits \[-8000, 8000\]"):
        gantry.driver.start(Motion("move", "stud_1", Pose(9.0, 0.0, 0.3, TOOL_DOWN)))
    gantry.twin.sync()
    assert not any(e["kind"] == "setpoint" for e in gantry.twin.events)
    # the drive's own limit stands behind the box's: a raw set-point past it is clamped (bit 11)
    x.set_point(9_000_000)
    assert gantry.wait_for(lambda: x.statusword & SW_ACK and x.statusword & SW_LIMIT, 2.0)
    assert next(e for e in gantry.twin.events if e["kind"] == "setpoint")["target"] == 8_000_000


def test_homing_runs_only_on_the_crews_acknowledgement() -> None:
    gantry = default_gantry(10)
    axes = dict(gantry.axes)
    axes["z"] = axes["z"].model_copy(update={"homing": HomingSettings(method=17, offset=25.0, speed_switch=500.0)})
    rig = CanopenRig(robots={"r": gantry.model_copy(update={"axes": axes})})
    try:
        status = rig.driver.status()
        assert status.mode is RobotMode.FAULT and "not homed" in status.why and "'home'" in status.why
        with pytest.raises(CobotError, match="not homed"):
            rig.driver.start(Motion("move", "stud_1", TARGET))
        rig.twin.sync()
        assert "homing" not in rig.twin.kinds(13)  # connect and enable did not home it
        z = rig.driver.axes[2]
        assert (z.node.sdo[0x6098].raw, z.node.sdo[0x607C].raw) == (17, 25_000)
        rig.driver.acknowledge("home", "crew:anna")
        assert rig.twin.kinds(13)[-2:] == ["homing", "homed"]
        assert z.node.sdo[0x6060].raw == 1 and z.node.sdo[0x6061].raw == 1  # back in profile position
        assert rig.wait_for(lambda: z.position == pytest.approx(25.0), 1.0)
        assert rig.driver.status().available
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert _done(rig, rig.driver, handle) is MotionState.SUCCEEDED
    finally:
        rig.close()


def _load_map_and_move(controller: Path, joint: Path) -> dict:
    """A gantry with a positioning controller's EDS on X and a joint module's DCF on Y: load, map, pick."""
    gantry = default_gantry(10)
    axes = dict(gantry.axes)
    axes["x"] = axes["x"].model_copy(update={"eds": str(controller)})
    axes["y"] = axes["y"].model_copy(update={"eds": str(joint)})
    rig = CanopenRig(robots={"r": gantry.model_copy(update={"axes": axes})})
    try:
        info = rig.driver.info()["axes"]
        assert info["x"]["vendor_id"] == 251  # the identity object as the drive answers it
        assert any(n.startswith("dropped DOMAIN object") for n in info["x"]["notes"])
        assert "no event timer: the status PDO comes only on change" in info["x"]["notes"]
        assert {"no 605Ah quick stop option", "no 6066h following error time out"} <= set(info["x"]["notes"])
        assert {"no 6084h profile deceleration", "no 6085h quick stop deceleration"} <= set(info["y"]["notes"])
        x, y = rig.driver.axes[:2]
        assert x.rx[(0x6040, 0)].pdo_parent is x.rx[(0x607A, 0)].pdo_parent  # mapped by object
        assert [v.index for v in x.node.tpdo[1]] == [0x6041, 0x6061]
        assert [v.index for v in y.node.tpdo[1]] == [0x6041, 0x6061]
        handle = rig.driver.start(Motion("pick", "stud_1", TARGET, 0.05))
        assert _done(rig, rig.driver, handle) is MotionState.SUCCEEDED
        assert rig.peer_values()[:2] == pytest.approx([450.0, -120.0])
        return info
    finally:
        rig.close()


def test_a_vendors_eds_and_dcf_load_map_and_move(tmp_path: Path) -> None:
    # project-written descriptions in a positioning controller's and a joint module's layouts
    layouts = vendor_layouts.write(tmp_path)
    controller, joint = layouts["positioning-controller"], layouts["joint-module"]
    assert "[2100]" in controller.read_text() and "Event timer" not in controller.read_text()
    info = _load_map_and_move(controller, joint)
    assert "dropped DOMAIN object 2100h without a data type" in info["x"]["notes"]


VENDOR_DIR = os.environ.get("FRAMEWRIGHT_VENDOR_EDS_DIR")


@pytest.mark.skipif(not VENDOR_DIR, reason="FRAMEWRIGHT_VENDOR_EDS_DIR unset: no real vendor files (none are shipped)")
def test_the_real_vendor_files_load_map_and_move() -> None:
    folder = Path(VENDOR_DIR or ".")
    controller, joint = sorted(folder.glob("*.eds")), sorted(folder.glob("*.dcf"))
    assert controller and joint, f"{folder}: needs a positioning controller's .eds and a joint module's .dcf"
    _load_map_and_move(controller[0], joint[0])


@pytest.mark.parametrize(("layout", "name"), [("framewright-axis", "no-target.eds"), ("joint-module", "no-target.dcf")])
def test_a_description_lacking_607Ah_is_refused_in_one_line_naming_the_node_and_the_object(
        tmp_path: Path, layout: str, name: str) -> None:
    source = eds_path(layout) if layout == "framewright-axis" else vendor_layouts.write(tmp_path)[layout]
    text = source.read_text()
    cut = text.index("[607A]")
    lacking = tmp_path / name
    lacking.write_text(text[:cut] + text[text.index("\n[", cut + 1) + 1:])
    gantry = default_gantry(10)
    axes = dict(gantry.axes)
    axes["y"] = axes["y"].model_copy(update={"eds": str(lacking)})
    from appliance.execution.settings import CanopenSettings

    driver = CanopenCobot("r", gantry.model_copy(update={"axes": axes}), CanopenSettings(interface="virtual"))
    with pytest.raises(CobotConnectionError) as refused:
        driver.connect(1.0)
    assert str(refused.value) == f"r: node 12 ({name}): the device description lacks 607Ah target position"


def test_bad_robot_descriptions_are_one_line_before_anything_moves(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="a gantry has axes x, y, z, c; missing \\['c'\\]"):
        GantrySettings(axes={n: a for n, a in default_gantry(10).axes.items() if n != "c"})
    arm = ur5e_arm()
    with pytest.raises(ValueError, match="the DH model has 5 rows for 6 joints"):
        ArmSettings(joints=arm.joints, model=KinematicModel(dh=arm.model.dh[:5]))
    missing = arm.model_copy(update={"model": KinematicModel(urdf=str(tmp_path / "nowhere.urdf"))})
    from appliance.execution.settings import CanopenSettings

    with pytest.raises(ConfigError, match="execution.canopen.robots.a: kinematic model .*nowhere.urdf does not load"):
        CanopenCobot("a", missing, CanopenSettings(interface="virtual"))


def test_the_arm_picks_and_places_a_member_and_refuses_a_pose_out_of_reach() -> None:
    rig = CanopenRig(robots={"arm": ur5e_arm()}, heartbeat_ms=500, box_timeout_ms=2000)  # not a liveness test
    try:
        pick = rig.driver.start(Motion("pick", "stud_1", TARGET, 0.05))
        assert _done(rig, rig.driver, pick) is MotionState.SUCCEEDED, rig.driver.poll(pick)
        assert rig.driver.status().holding == "stud_1"
        closed = rig.grips("arm")[-1]
        assert closed[1] and closed[2][:3] == pytest.approx(TARGET.as_list()[:3], abs=1e-3)  # at the stock
        place = Pose(0.30, 0.25, 0.25, TOOL_DOWN, 0.0, math.radians(-45))
        put = rig.driver.start(Motion("install", "stud_1", place, 0.05))
        assert _done(rig, rig.driver, put) is MotionState.SUCCEEDED, rig.driver.poll(put)
        opened = rig.grips("arm")[-1]
        assert not opened[1] and opened[2][:3] == pytest.approx(place.as_list()[:3], abs=1e-3)
        assert rig.driver.status().holding is None
        rig.twin.sync()
        before = len(rig.twin.events)
        with pytest.raises(CobotCommandError, match="no IK solution reaches"):
            rig.driver.start(Motion("move", "stud_1", Pose(2.0, 0.0, 0.3, TOOL_DOWN)))
        rig.twin.sync()
        assert not any(e["kind"] == "setpoint" for e in rig.twin.events[before:])
    finally:
        rig.close()


def test_a_gantry_and_an_arm_lift_one_member_together() -> None:
    gantry = default_gantry(10)
    rig = CanopenRig(robots={"gantry": gantry, "arm": ur5e_arm()}, heartbeat_ms=500, box_timeout_ms=2000)
    try:
        ends = {"gantry": Pose(0.45, -0.12, 0.30, TOOL_DOWN), "arm": Pose(0.40, 0.10, 0.30, TOOL_DOWN)}
        for kind in ("co_pick", "co_install", "release"):
            handles = {}
            for name, end in ends.items():
                target = end if kind == "co_pick" else end.raised(0.02)
                handles[name] = rig.drivers[name].start(Motion(kind, "plate", target, 0.05, partners=(
                    "arm" if name == "gantry" else "gantry",)))
            for name, handle in handles.items():
                assert _done(rig, rig.drivers[name], handle) is MotionState.SUCCEEDED, rig.drivers[name].poll(handle)
            holding = {rig.drivers[n].status().holding for n in ends}
            assert holding == ({None} if kind == "release" else {"plate"})
        for name in ends:
            assert [g[1] for g in rig.grips(name)] == [True, False]  # closed once, opened once: at release
    finally:
        rig.close()
