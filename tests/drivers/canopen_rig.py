"""CANopen robots against their drive twins, each robot's drives in its own process, over the
loopback CAN bridge (the project's socketcand server): the box's side is this process."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from appliance.execution.canopen_robots import (
    ArmSettings,
    AxisSettings,
    GantrySettings,
    KinematicModel,
    default_gantry,
)
from appliance.execution.settings import ActionDurations, CanopenSettings
from drivers.cobots.canopen.bridge import Bridge
from drivers.cobots.canopen.driver import CanopenCobot, CobotNotReadyError
from drivers.cobots.canopen.kinematics import kinematics_of
from drivers.cobots.canopen.twins import twin_nodes
from tests.conftest import REPO

#: a UR5e-sized arm (its published DH table), joints on nodes 41-46
UR5E_DH = [(0.1625, 0.0, 90.0, 0.0), (0.0, -0.425, 0.0, 0.0), (0.0, -0.3922, 0.0, 0.0),
           (0.1333, 0.0, 90.0, 0.0), (0.0997, 0.0, -90.0, 0.0), (0.0996, 0.0, 0.0, 0.0)]


def ur5e_arm(base_node: int = 40, velocity: float = 180.0) -> ArmSettings:
    """A six-joint arm of CiA 402 drives (0.001 degree increments), gripper on joint 6's outputs."""
    joints = [AxisSettings(node_id=base_node + i + 1, joint="rotary", min=-360.0, max=360.0,
                           velocity=velocity, acceleration=4 * velocity, following_error=20.0)
              for i in range(6)]
    return ArmSettings(joints=joints, model=KinematicModel(dh=UR5E_DH),
                       gripper={"node_id": base_node + 6, "grip_s": 0.1})


def fast_gantry(base_node: int, factor: float = 6.0) -> GantrySettings:
    """The default gantry with `factor` times its speed and acceleration (quick loop tests)."""
    gantry = default_gantry(base_node)
    axes = {n: a.model_copy(update={"velocity": a.velocity * factor, "acceleration": a.acceleration * factor,
                                    "following_error": a.following_error * factor})
            for n, a in gantry.axes.items()}
    return gantry.model_copy(update={"axes": axes})


def wait_for(predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Check predicate every 5 ms until it holds or the time is up."""
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


class DriveProcess:
    """One robot's drive twin process; its JSON events are read as they come."""

    def __init__(self, port: int, nodes: str, *extra: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "drivers.cobots.canopen.drive_twin", "--nodes", nodes, "--port", str(port),
             *extra], cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.events: list[dict[str, Any]] = []
        self.moving: dict[int, bool] = {}
        self.targets: dict[int, int] = {}
        self.positions: dict[int, int] = {}  # each node's position actual at its last event
        self.output_changes: list[tuple[float, int, int, dict[int, int]]] = []  # (t, node, outputs, positions)
        self.cond = threading.Condition()
        self._pings = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if not self.wait(lambda: any(e["kind"] == "ready" for e in self.events), 30.0):
            self.close()
            raise RuntimeError(f"drive twin {nodes} did not start")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                event = json.loads(line)
            except ValueError:
                continue
            with self.cond:
                self.events.append(event)
                node, kind = event.get("node"), event["kind"]
                if node is not None and "position" in event:
                    self.positions[node] = event["position"]
                if kind == "outputs":
                    self.output_changes.append((event["t"], node, event["outputs"], dict(self.positions)))
                if kind in ("setpoint", "homing"):
                    self.moving[node] = True
                    if kind == "setpoint":
                        self.targets[node] = event["target"]
                elif kind in ("reached", "stopped", "fault", "homed", "silent"):
                    self.moving[node] = False
                self.cond.notify_all()

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        with self.cond:
            return self.cond.wait_for(predicate, timeout_s)

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def sync(self) -> None:
        """Wait until the twin has written every event it made before now."""
        self._pings += 1
        n = str(self._pings)
        self.send(f"ping {n}")
        assert self.wait(lambda: any(e["kind"] == "pong" and e["n"] == n for e in self.events[-50:]), 10.0)

    def kinds(self, node: int) -> list[str]:
        return [e["kind"] for e in list(self.events) if e.get("node") == node]

    def close(self) -> None:
        try:
            self.send("quit")
            self.proc.wait(timeout=5)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait(timeout=5)


class CanopenRig:
    """Robots (default: the default gantry per name) with their drive twins on one loopback bus,
    at the site's heartbeat defaults (200 ms, the drives stop 1 s after the box's last)."""

    def __init__(self, names: tuple[str, ...] = ("r",), robots: dict[str, GantrySettings | ArmSettings] | None = None,
                 heartbeat_ms: int = 200, connect: bool = True, enable: bool = True, box_timeout_ms: int = 1000,
                 durations: float = 2.0) -> None:
        robots = robots or {n: default_gantry(10 * (i + 1)) for i, n in enumerate(names)}
        self.robots = robots
        self.bridge = Bridge().start()
        self.heartbeat_s = heartbeat_ms / 1000
        self.settings = CanopenSettings(interface="socketcand", port=self.bridge.port, heartbeat_ms=heartbeat_ms,
                                        box_timeout_ms=box_timeout_ms, sdo_timeout_s=1.0, robots=robots)
        self.twins: dict[str, DriveProcess] = {}
        try:
            for name, robot in robots.items():
                self.twins[name] = DriveProcess(self.bridge.port, twin_nodes(robot, self.settings.eds))
        except RuntimeError:
            self.close()
            raise
        d = ActionDurations(move=durations, pick=durations, install=durations, co_pick=durations,
                            co_install=durations, release=durations, put_back=durations, retreat=durations)
        self.drivers = {n: CanopenCobot(n, r, self.settings, d) for n, r in robots.items()}
        self.name = next(iter(robots))
        self.driver = self.drivers[self.name]
        self.twin = self.twins[self.name]
        if connect:
            for driver in self.drivers.values():
                driver.connect(5.0)
                if enable:  # the crew's start-up acknowledgement (homing, when needed, is the test's)
                    try:
                        driver.acknowledge("enable", "rig")
                    except CobotNotReadyError as exc:
                        if "not homed" not in exc.message:
                            raise

    def nodes(self, name: str | None = None) -> list[int]:
        return [a.node_id for a in kinematics_of(self.robots[name or self.name]).axes]

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        return wait_for(predicate, timeout_s)

    def inject(self, kind: str, name: str | None = None) -> None:
        """fault (the first axis), protective_stop (every drive's quick-stop input), lost, emergency_stop."""
        nodes = self.nodes(name)
        twin_kind = {"protective_stop": "quick_stop", "emergency_stop": "power_off"}.get(kind, kind)
        for node in nodes[:1] if kind == "fault" else nodes:
            self.twins[name or self.name].send(f"inject {node} {twin_kind}")
        self.twins[name or self.name].sync()

    def peer_moving(self, name: str | None = None) -> bool:
        twin = self.twins[name or self.name]
        twin.sync()
        return any(twin.moving.get(n, False) for n in self.nodes(name))

    def peer_values(self, name: str | None = None) -> list[float] | None:
        """The last set-point of every axis, in axis units (the robot's own side's record)."""
        twin, kin = self.twins[name or self.name], kinematics_of(self.robots[name or self.name])
        if any(a.node_id not in twin.targets for a in kin.axes):
            return None
        return [twin.targets[a.node_id] / float(a.increments_per_unit) * a.direction + a.offset  # type: ignore[arg-type]
                for a in kin.axes]

    def values_of(self, name: str, increments: dict[int, int]) -> list[float]:
        """Drive positions (increments by node) as axis values (mm, degrees)."""
        axes = kinematics_of(self.robots[name]).axes
        return [increments.get(a.node_id, 0) / float(a.increments_per_unit) * a.direction + a.offset  # type: ignore[arg-type]
                for a in axes]

    def grips(self, name: str) -> list[tuple[float, bool, list[float]]]:
        """The gripper output switching on the robot's own side: (time, closed, tool pose there)."""
        robot = self.robots[name]
        grip, kin = robot.gripper, kinematics_of(robot)
        if grip is None:
            return []
        return [(t, bool(out >> grip.bit & 1), kin.forward(self.values_of(name, at)).as_list())
                for t, node, out, at in list(self.twins[name].output_changes) if node == grip.node_id]

    def peer_target(self, name: str | None = None) -> list[float] | None:
        values = self.peer_values(name)
        if values is None:
            return None
        return kinematics_of(self.robots[name or self.name]).forward(values).as_list()

    def close(self) -> None:
        for driver in getattr(self, "drivers", {}).values():
            driver.close()
        for twin in self.twins.values():
            twin.close()
        self.bridge.close()
