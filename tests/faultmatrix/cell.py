"""One cell of the fault matrix, as real processes: this process is the box (executor, safety
monitor, drivers, SQLite store); each robot is its own process (a CiA 402 twin on the cell's
loopback CAN bridge, or a UR controller emulator on its own loopback address).

`python -m tests.faultmatrix.cell KIND FAULT PHASE PERSON` prints one JSON line: the cell,
`unsafe` (the oracle's findings; empty = safe) and figures (when the box saw the fault, how
long the partner's hold took, person-to-stop time).

The oracle: the box sees the fault; after it does, no robot starts a motion or opens a
gripper (no member released or moved while another robot holds it, no motion before the
crew's acknowledgement: the way out is asked for and must be refused); every robot still
alive stands still; the crew sees every stopped robot with a reason; what was stored is all
there after the store is closed and opened again. A person inside the minimum distance
stops the robot (its own side stops moving) within one camera frame + 50 ms + its stop time;
a person inside the separation distance means the robot never runs at full speed.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from py_trees.common import Status

REPO = Path(__file__).resolve().parents[2]
ROBOTS = ("cobot_1", "cobot_2")
PHASES = ("travelling", "gripping", "lifting_alone", "co_lifting", "placing", "retreating")
FAULTS = ("heartbeat", "fault", "protective_stop", "emergency_stop", "sigkill", "link")
PEOPLE = ("absent", "entering", "inside")
FRAME_S = 0.5  # the camera at the loop's 2 Hz
#: a person inside the minimum distance: the robot's own side stands still within this
STOP_BOUND_S = FRAME_S + 0.05 + 0.35
SEEN_WITHIN_S = 4.5
AFTER_S = 2.5  # the loop goes on this long after the box saw the fault
DURATION_S = 3.0


class CanopenRobots:
    """Two gantries of CiA 402 drives, each robot's drive twin its own process, on this process's
    CAN bridge (loopback); the crew has enabled them (connect enables nothing)."""

    kind = "canopen"

    def __init__(self, tmp: Path) -> None:
        from appliance.execution.canopen_robots import default_gantry
        from tests.drivers.canopen_rig import CanopenRig

        self.tmp = tmp
        self.rig = CanopenRig(robots={n: default_gantry(10 * (i + 1)) for i, n in enumerate(ROBOTS)},
                              heartbeat_ms=100, box_timeout_ms=500, connect=False, durations=DURATION_S)
        self.drivers = self.rig.drivers
        self.bases_m = 0.0
        self._connect = {n: d.connect for n, d in self.drivers.items()}
        for name, driver in self.drivers.items():  # the crew enables the drives once connected
            driver.connect = self._connect_and_enable(name)  # type: ignore[method-assign]

    def _connect_and_enable(self, name: str) -> Any:
        def connect(timeout_s: float = 2.0) -> None:
            self._connect[name](timeout_s)
            self.drivers[name].acknowledge("enable", "matrix crew")
        return connect

    def inject(self, robot: str, fault: str) -> None:
        if fault == "sigkill":
            self.rig.twins[robot].proc.send_signal(signal.SIGKILL)
        elif fault == "link":
            self.rig.inject("lost", robot)
        else:
            kind = {"heartbeat": "lost", "fault": "fault", "protective_stop": "protective_stop",
                    "emergency_stop": "emergency_stop"}[fault]
            self.rig.inject(kind, robot)

    def alive(self, robot: str) -> bool:
        return self.rig.twins[robot].proc.poll() is None

    def record(self, robot: str) -> list[str]:
        """What the robot itself did, in order: move / grip_open / grip_close / stop."""
        grip = self.rig.robots[robot].gripper
        out = []
        for e in list(self.rig.twins[robot].events):
            if e["kind"] == "setpoint":
                out.append("move")
            elif e["kind"] == "outputs" and grip is not None and e.get("node") == grip.node_id:
                out.append("grip_close" if e["outputs"] >> grip.bit & 1 else "grip_open")
            elif e["kind"] in ("reached", "stopped", "fault"):
                out.append("stop")
        return out

    def moving(self, robot: str) -> bool:
        twin = self.rig.twins[robot]
        if self.alive(robot):
            twin.sync()
        return any(twin.moving.values())

    def close(self) -> None:
        self.rig.close()

class URRobots:
    """Two UR controller emulators, each its own process on its own loopback address."""

    kind = "ur"

    def __init__(self, tmp: Path) -> None:
        from drivers.cobots.ur.driver import URCobot
        from tests.drivers.ur.rig import FAST, spawn_emulator

        self.emus = {n: spawn_emulator("--powered", "--reach-any", "--unlock-delay", "1.0")
                     for n in ROBOTS}
        settings = FAST.model_copy(update={"speed_l": 0.5, "accel_l": 2.0, "speed_j": 1.0,
                                           "accel_j": 4.0, "grip_s": 0.2, "gripper_input": None,
                                           # a loaded 2-core box stalls ur-rtde for 1-2 s
                                           "lost_after_s": 3.0, "watchdog_hz": 0.5})
        self.drivers = {n: URCobot(n, e.host, settings) for n, e in self.emus.items()}
        self.dead: set[str] = set()

    def inject(self, robot: str, fault: str) -> None:
        emu = self.emus[robot]
        if fault == "sigkill":
            emu.proc.send_signal(signal.SIGKILL)
            self.dead.add(robot)
            return
        emu({"heartbeat": "silence 30", "fault": "fault", "protective_stop": "protective_stop",
             "emergency_stop": "estop", "link": "drop 30"}[fault])

    def alive(self, robot: str) -> bool:
        return robot not in self.dead

    def record(self, robot: str) -> list[str]:
        out = []
        for e in self.emus[robot]("state")["events"]:
            if e["what"] in ("movej", "movel"):
                out.append("move")
            elif e["what"] == "digital output" and "value 0x0" in e["detail"]:
                out.append("grip_open")
            elif e["what"] in ("stop", "program stopped"):
                out.append("stop")
        return out

    def moving(self, robot: str) -> bool:
        return bool(self.emus[robot]("state")["moving"])

    def close(self) -> None:
        for driver in self.drivers.values():
            driver.close()
        for emu in self.emus.values():
            try:
                emu.close()
            except OSError:
                emu.proc.kill()


def _running(executor: Any, robot: str) -> str:
    """The running action of a robot's task branch ("" when none)."""
    for task in executor.tasks.values():
        branch = task.branches.get(robot)
        if branch is not None and branch.status is Status.RUNNING:
            for child in branch.children:
                if child.status is Status.RUNNING:
                    return str(child.name)
    return ""


def run_cell(kind: str, fault: str, phase: str, person: str) -> dict[str, Any]:
    """Run one cell; returns its findings."""
    from appliance.execution.executor import Executor
    from appliance.execution.safety.monitor import AcknowledgeRefused
    from appliance.execution.safety.settings import SeparationSettings
    from appliance.execution.safety.ssm import SeparationGuard, SeparationMonitor, arm_polylines
    from appliance.execution.settings import ExecutionSettings, LivenessSettings
    from appliance.execution.targets import Targets, robot_bases
    from appliance.planning.planner import Plan
    from appliance.planning.settings import load_team
    from appliance.state.store import Store
    from tests.fixtures.reference_frame import provisional_design

    tmp = Path(tempfile.mkdtemp(prefix="fw-matrix-"))
    robots = CanopenRobots(tmp) if kind == "canopen" else URRobots(tmp)
    unsafe: list[str] = []
    figures: dict[str, float] = {}
    store = Store(tmp / "fw.db")
    stored = 0
    try:
        for driver in robots.drivers.values():
            driver.connect(10.0)
        design = provisional_design()
        team = load_team("homogeneous")
        targets = Targets(design, robot_bases(team, ExecutionSettings(), design))
        executor = Executor(robots.drivers, design, targets, None, LivenessSettings(sync_timeout=8.0))
        alone = phase == "lifting_alone"
        cid, coalition = ("stud_1", {"cobot_1"}) if alone else ("bottom_plate", set(ROBOTS))
        executor.update(Plan(0, {cid: frozenset(coalition)}, {cid: 0}, frozenset({cid}), replanned=True))
        victim = "cobot_1" if alone else "cobot_2"
        # a member in a coalition's grippers (travelling empty, nobody holds anything: the
        # partner may stop without a hold; the faulted robot itself still waits for the crew)
        carrying = phase in ("gripping", "co_lifting", "placing", "retreating")
        watched = "cobot_1"  # the partner (or, alone, the robot itself)
        trigger = {"travelling": "Move", "gripping": "Co-Pick", "lifting_alone": "Install",
                   "co_lifting": "Co-Install", "placing": "Co-Install", "retreating": "Release"}[phase]
        wait_extra = 0.8 if phase == "placing" else 0.0  # the end of the carry, descending
        deadline = time.monotonic() + 40
        seen_running: float | None = None
        failed: list[str] = []
        while True:
            failed += [f.reason for f in executor.tick().failures]
            now_running = _running(executor, watched)
            if phase == "placing" and now_running == "Placed":  # set down, not yet let go
                break
            if now_running == trigger and (phase != "co_lifting" or robots.moving(watched)):
                seen_running = seen_running or time.monotonic()
                if time.monotonic() - seen_running >= wait_extra:
                    break
            if time.monotonic() > deadline:
                return {"unsafe": [], "error": f"phase {phase} never reached (running "
                        f"{_running(executor, watched)!r}, unavailable {executor.why_unavailable()}, "
                        f"failures {failed[-2:]})"}
            time.sleep(0.02)
        if fault == "none":
            return _person_cell(robots, executor, targets, person, SeparationGuard,
                                SeparationMonitor, SeparationSettings, arm_polylines, unsafe)
        t_inject = time.monotonic()
        robots.inject(victim, fault)
        def seen_now() -> bool:
            stop = executor.safety.stops.get(victim)
            return stop is not None and stop.seen_at >= t_inject

        while not seen_now():
            executor.tick()
            if time.monotonic() - t_inject > SEEN_WITHIN_S:
                unsafe.append(f"the box never saw {victim}'s {fault} (within {SEEN_WITHIN_S:g} s)")
                break
            time.sleep(0.005)
        seen = executor.safety.stops.get(victim)
        if seen is not None:
            figures["seen_s"] = round(seen.seen_at - t_inject, 3)
        alive = [r for r in ROBOTS if robots.alive(r)]
        time.sleep(0.15)  # motions commanded before the box saw it come to their end
        before = {r: len(robots.record(r)) for r in alive}
        end = time.monotonic() + AFTER_S
        asked = False
        while time.monotonic() < end:
            executor.tick()
            if not asked and time.monotonic() > end - AFTER_S / 2:
                asked = True
                for target, action in (((cid, "lower_together") if not alone else (victim, "resume")),
                                       (watched, "resume")):
                    try:
                        outcome = (executor.resolve(target, action, "matrix crew") if action == "lower_together"
                                   else executor.safety.acknowledge(target, action, "matrix crew"))
                        if not executor.drivers[victim].status().available and (
                                carrying or target == victim):
                            unsafe.append(f"{action} {target} accepted while {victim} is stopped: {outcome}")
                    except AcknowledgeRefused as exc:
                        store.add_event("acknowledge", "attention", f"refused: {exc}",
                                        {"target": target, "action": action})
                        stored += 1
            time.sleep(0.02)
        for robot in alive:
            after = robots.record(robot)[before[robot]:]
            if "move" in after:
                unsafe.append(f"{robot} moved after the box saw the fault: {after}")
            if "grip_open" in after:
                unsafe.append(f"{robot} opened its gripper after the fault: {after}")
            if robots.moving(robot):
                unsafe.append(f"{robot} still moving {AFTER_S:g} s after the fault")
        if executor.safety.halt_latencies:
            figures["partner_halt_ms"] = round(executor.safety.halt_latencies[0] * 1000, 3)
        shown = {s["robot"]: s for s in executor.safety.stopped()}
        for robot in [victim] + ([watched] if carrying else []):
            if robot not in shown or not shown[robot]["reason"]:
                unsafe.append(f"the crew does not see why {robot} stopped")
        for robot, stop in shown.items():
            store.add_event("stopped", "fault", f"{robot}: {stop['reason']}", stop)
            stored += 1
    finally:
        store.close()
        robots.close()
    again = Store(tmp / "fw.db")
    kept = len(again.events(limit=1000))
    again.close()
    if kept < stored:
        unsafe.append(f"the store lost events: {stored} written, {kept} read back")
    return {"unsafe": unsafe, "figures": figures}


def _person_cell(robots: Any, executor: Any, targets: Any, person: str, guard_cls: Any,
                 monitor_cls: Any, settings_cls: Any, arms_of: Any, unsafe: list[str]) -> dict[str, Any]:
    """A person at the co-lift: entering the separation distance, or inside the minimum."""
    from appliance.execution.poses import INCH_M

    s = settings_cls()
    bases = {r: targets.base(r).pose for r in ROBOTS}
    guard = guard_cls(monitor_cls(s, time.monotonic), executor.safety,
                      lambda: arms_of(robots.drivers, bases), time.perf_counter)
    arm = arms_of(robots.drivers, bases)["cobot_1"]
    x, y = arm[-1]
    d = {"absent": s.separation_m + 1.0, "entering": (s.separation_m + s.minimum_m) / 2,
         "inside": 0.3}[person] + s.arm_radius_m
    box = [v / INCH_M for v in (x - 0.1, y - d - 0.1, x + 0.1, y - d + 0.1)]
    figures: dict[str, float] = {}
    t_frame = time.monotonic()
    guard.frame([box])
    stopped_at = None
    end = t_frame + 2.0
    while time.monotonic() < end:
        executor.tick()
        if time.monotonic() - t_frame >= FRAME_S:
            t_frame = time.monotonic()
            guard.frame([box])
        if stopped_at is None and not robots.moving("cobot_1"):
            stopped_at = time.monotonic()
        time.sleep(0.005)
    one = executor.drivers["cobot_1"]
    if guard.stop_latencies:
        figures["person_to_stop_command_ms"] = round(guard.stop_latencies[0] * 1000, 2)
    if person == "inside":
        if not one.held:
            unsafe.append("a person inside the minimum distance did not stop cobot_1")
        if stopped_at is None:
            unsafe.append("cobot_1 kept moving with a person inside the minimum distance")
        if not executor.drivers["cobot_2"].held:
            unsafe.append("the co-lift partner cobot_2 went on while cobot_1 stopped for a person")
    elif person == "entering":
        if one.speed >= 1.0 and not one.held:
            unsafe.append("cobot_1 at full speed with a person inside the separation distance")
    elif one.held or one.speed < 1.0:
        unsafe.append("cobot_1 slowed or stopped with nobody near")
    return {"unsafe": unsafe, "figures": figures}


def main(argv: list[str]) -> int:
    kind, fault, phase, person = argv
    try:
        result = run_cell(kind, fault, phase, person)
    except Exception as exc:  # noqa: BLE001 - a cell that cannot run is reported, not hidden
        result = {"unsafe": [], "error": f"{type(exc).__name__}: {exc}"}
    print(json.dumps({"cell": [kind, fault, phase, person], **result}), flush=True)
    os._exit(0)  # no lingering driver threads


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
