"""`framewright run` SIGKILLed while its robots move, on both kinds: the robots stop by themselves.

The service drives two robots (CANopen twins over the loopback CAN bridge, or UR controller
emulators) as real processes. When a robot moves, the service is killed with SIGKILL, and
with it every ur-rtde link process it started (as systemd kills the unit's whole cgroup),
so nothing of the box can stop the arms. On the robots' side: each arm that moved stands
still within its own timeout (CANopen 1016h consumer: EMCY 8130h; UR: the RTDE watchdog),
the partner does not carry on, and the gripper still holds what it held (nothing dropped).
CANopen twins outlive the box like real arms, and so do UR emulators the test starts as
processes of their own ("ur-standalone": the site points each robot's `host` at one; the
service's own UR twins exit 10 s after it): started again on its store, the service has
each robot that still grips put its member back where it picked it before anything else,
and its first plan gives the task out again.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from appliance.execution.settings import CanopenSettings
from drivers.cobots.canopen.twins import runtime_dir, stop_twins
from tests.box.test_boot import Boot
from tests.conftest import REPO

pytestmark = pytest.mark.skipif(not os.environ.get("FRAMEWRIGHT_BOX_TESTS"),
                                reason="whole-service SIGKILL tests run in make test-box")

ROBOTS = ("cobot_1", "cobot_2")
PIN = "583920"  # the crew PIN of these tests' site (a systemd credential)
SLACK_S = 0.6  # scheduling on a shared 2-core machine


def _procs(module: str, *words: str) -> list[int]:
    """Pids whose command line runs `module` with all of `words` among its arguments."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            args = cmdline.read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if module in args and all(w in args for w in words):
            found.append(int(cmdline.parent.name))
    return found


class CanopenPeers:
    """The drive twins' own event logs (one JSON line per event, wall-clock times), one file a robot."""

    kind = "canopen"
    same_pose = 1e-5  # the drives' positions (1 um increments)
    waits_for_crew = True  # drives faulted by the box's heartbeat loss: only the crew resets them

    def __init__(self) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        # the drives tolerate a 2 s silent box: a service loaded by its first perception stalls
        # its socketcand heartbeat thread for about a second on a shared 2-core machine
        self.settings = CanopenSettings(port=port, box_timeout_ms=2000)
        self.line = (f"execution: {{driver: canopen, canopen: {{twins: true, port: {port}, "
                     "box_timeout_ms: 2000}}")
        self.stops_within_s = self.settings.box_timeout_ms / 1000 + SLACK_S

    def _events(self, robot: str) -> list[dict[str, Any]]:
        path = runtime_dir(self.settings) / f"{robot}.events"
        if not path.exists():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

    def moving(self, robot: str) -> bool:
        last: dict[int, str] = {}
        for e in self._events(robot):
            if e["kind"] in ("setpoint", "reached", "stopped", "fault"):
                last[e["node"]] = e["kind"]
        return any(k == "setpoint" for k in last.values())

    def stopped(self, robot: str, since: float) -> tuple[float, str] | None:
        """(seconds after `since`, why) of its first stop after `since` (a stop ramp or a fault)."""
        for e in self._events(robot):
            if e["kind"] in ("stopped", "fault") and e["t"] >= since:
                return e["t"] - since, e.get("why", "")
        return None

    def moved_after(self, robot: str, t: float) -> bool:
        return any(e["kind"] == "setpoint" and e["t"] > t for e in self._events(robot))

    def gripping(self, robot: str) -> bool:
        """Whether the gripper output (bit 16 of the Z drive's 60FEh) is on."""
        grips = self.grips(robot)
        return bool(grips) and grips[-1][1]

    def grips(self, robot: str) -> list[tuple[float, bool, list[float]]]:
        """(time, closes, tool position) of every gripper output change, from the drives' positions."""
        from appliance.execution.canopen_robots import default_gantry
        from drivers.cobots.canopen.kinematics import GantryKinematics

        gantry = default_gantry(10 * int(robot[-1]))
        kin, grip = GantryKinematics(gantry), gantry.gripper
        assert grip is not None
        positions: dict[int, int] = {}
        out = []
        for e in self._events(robot):
            positions[e["node"]] = e["position"]
            if e["kind"] == "outputs" and e["node"] == grip.node_id:
                values = [positions.get(a.node_id, 0) / float(a.increments_per_unit) for a in kin.axes]  # type: ignore[arg-type]
                out.append((e["t"], bool(e["outputs"] >> grip.bit & 1), kin.forward(values).as_list()[:3]))
        return out

    def close(self) -> None:
        stop_twins(self.settings)


class URPeers:
    """The emulators' control ports (state, event log); they are the robots' controllers."""

    kind = "ur"
    same_pose = 0.005  # the TCP the controller had when the tool output changed, m
    GRIP = re.compile(r"tool_digital_output mask (0x[0-9a-f]+) value (0x[0-9a-f]+) at \[(.*)\]")

    def __init__(self, standalone: bool = False, powered: bool = True) -> None:
        from drivers.cobots.ur.twins import twin_host

        self.hosts = {r: twin_host(r) for r in ROBOTS}
        self.line = "execution: {driver: ur, ur: {twins: true, speed_l: 1.5, speed_j: 2.0}}"
        self.own: list[subprocess.Popen[str]] = []
        if standalone:  # controllers of their own that outlive the box, as real arms do
            self.kind = "ur-standalone"
            # as at a site, a person powered each arm on and released its brakes at the teach
            # pendant before the service started: the box never does that by itself
            for host in self.hosts.values():
                self.own.append(subprocess.Popen(
                    [sys.executable, "-m", "drivers.cobots.ur.emulator", "--host", host, "--reach-any",
                     *(["--powered"] if powered else [])],
                    cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True))
            for proc in self.own:
                assert proc.stdout is not None and proc.stdout.readline().startswith("ready")
            robots = ", ".join(f"{r}: {{host: '{h}'}}" for r, h in self.hosts.items())
            self.line = (f"execution: {{driver: ur, ur: {{speed_l: 1.5, speed_j: 2.0}}, "
                         f"robots: {{{robots}}}}}")
        from appliance.execution.settings import URSettings

        self.stops_within_s = 1 / URSettings().watchdog_hz + 0.5 + SLACK_S  # period + ramp-down
        self.clients: dict[str, Any] = {}

    def _state(self, robot: str) -> dict[str, Any] | None:
        from drivers.cobots.ur.emulator import ControlClient

        try:
            client = self.clients.get(robot) or ControlClient(self.hosts[robot], timeout_s=1.0)
            self.clients[robot] = client
            return client("state")
        except OSError:
            self.clients.pop(robot, None)
            return None

    def moving(self, robot: str) -> bool:
        state = self._state(robot)
        return bool(state and state["moving"])

    def gripping(self, robot: str) -> bool:
        state = self._state(robot)
        return bool(state and state["tool_out"][0])

    def stopped(self, robot: str, since: float) -> tuple[float, str] | None:
        """(seconds after `since`, why) once the arm stands still and the program has ended
        (between two segments an arm also stands still for a moment)."""
        state = self._state(robot)
        if state is None or state["moving"] or state["runtime_state"] != "STOPPED":
            return None
        why = [e["detail"] for e in state["events"] if e["what"] == "program stopped"]
        return time.time() - since, why[-1] if why else ""

    def moved_after(self, robot: str, t: float) -> bool:
        return self.moving(robot)

    def grips(self, robot: str) -> list[tuple[float, bool, list[float]]]:
        """(controller time, closes, TCP) of every change of the gripper's tool output
        (the controller's recent events)."""
        state = self._state(robot)
        found = []
        for e in state["events"] if state else []:
            m = self.GRIP.fullmatch(e["detail"]) if e["what"] == "digital output" else None
            if m and int(m[1], 16) & 1:
                found.append((e["t"], bool(int(m[2], 16) & 1), [float(v) for v in m[3].split(",")]))
        return found

    def close(self) -> None:
        for client in self.clients.values():
            client.close()
        for proc in self.own:
            proc.terminate()
            proc.wait(timeout=10)
        for host in self.hosts.values():
            for pid in _procs("drivers.cobots.ur.emulator", host):
                os.kill(pid, signal.SIGTERM)


@pytest.fixture(params=["canopen", "ur", "ur-standalone"])
def peers(request: pytest.FixtureRequest) -> Iterator[Any]:
    if request.param != "canopen":
        pytest.importorskip("rtde_control")
    made = CanopenPeers() if request.param == "canopen" else URPeers(request.param == "ur-standalone")
    yield made
    made.close()


def test_sigkill_of_the_service_mid_motion_and_every_robot_stops_by_itself(tmp_path: Path, peers: Any) -> None:
    boot = Boot(tmp_path, {"extra": peers.line, "top": True, "part": "cobots"})
    try:
        boot.url()  # serving: the loop runs
        deadline = time.monotonic() + 120
        carrying = lambda: any(peers.moving(r) and peers.gripping(r) for r in ROBOTS)  # noqa: E731
        while not carrying():  # mid-motion with a member in the gripper
            assert time.monotonic() < deadline and boot.proc.poll() is None, \
                f"no robot carried a member: {boot.log.read_text()[-2000:]}"
            time.sleep(0.05)
        moving = [r for r in ROBOTS if peers.moving(r)]
        held = {r: peers.gripping(r) for r in ROBOTS}
        links = _procs("drivers.cobots.ur.linkproc", str(boot.proc.pid))
        killed = time.time()
        for pid in [boot.proc.pid, *links]:  # the unit's whole cgroup, as systemd kills it
            os.kill(pid, signal.SIGKILL)
        boot.proc.wait(timeout=10)
        end = time.monotonic() + peers.stops_within_s + 2
        stops: dict[str, Any] = {}
        while len(stops) < len(moving) and time.monotonic() < end:
            for robot in moving:
                stops[robot] = stops.get(robot) or peers.stopped(robot, killed)
            stops = {r: s for r, s in stops.items() if s}
            time.sleep(0.01)
        print(f"{peers.kind}: arms still after the SIGKILL: "
              + ", ".join(f"{r} {s[0]:.2f} s ({s[1]})" for r, s in stops.items()))
        assert set(stops) == set(moving), f"still moving: {sorted(set(moving) - set(stops))}"
        for robot, (after, why) in stops.items():
            assert after <= peers.stops_within_s, (robot, after, why)
            assert why, f"{robot} stopped without its own reason"
        # nobody carries on without the box, and nothing is dropped: grippers hold what they held
        settle = time.time()
        time.sleep(1.0)
        assert not any(peers.moved_after(r, settle) for r in ROBOTS)
        assert {r: peers.gripping(r) for r in ROBOTS} == held
        assert not _procs("drivers.cobots.ur.linkproc", str(boot.proc.pid))
        if getattr(peers, "waits_for_crew", False):
            _restart_leaves_faulted_drives_to_the_crew(tmp_path, peers, moving)
        elif peers.kind != "ur":  # these robots outlive the box, like real arms
            _restart_puts_the_member_back(tmp_path, peers, [r for r in ROBOTS if held[r]])
    finally:
        if boot.proc.poll() is None:
            boot.proc.kill()
        boot.proc.wait(timeout=30)


def _restart_leaves_faulted_drives_to_the_crew(tmp_path: Path, peers: Any, faulted: list[str]) -> None:
    """The service started again: drives the heartbeat loss faulted stay still (connect resets
    nothing), and the box says they wait for the crew."""
    import httpx

    again = Boot(tmp_path, {"extra": peers.line, "top": True, "part": "cobots"})
    try:
        url = again.url()
        restarted = time.time()
        end = time.monotonic() + 30
        with httpx.Client(base_url=url, timeout=5, trust_env=False) as client:
            while True:
                health = client.get("/health").json()
                text = json.dumps(health)
                detail = health.get("parts", {}).get("cobots", {}).get("detail", "")
                if all(f"{r}: fault" in detail for r in faulted):  # the drives' own fault state
                    break
                assert time.monotonic() < end, text[-2000:]
                time.sleep(0.2)
        time.sleep(1.0)
        assert not any(peers.moved_after(r, restarted) for r in ROBOTS)
        again.stop()
    finally:
        if again.proc.poll() is None:
            again.proc.kill()
        again.proc.wait(timeout=30)


def _restart_puts_the_member_back(tmp_path: Path, peers: Any, holding: list[str]) -> None:
    """The service started again on its store: each robot still gripping puts its member back
    where it picked it before anything else, and the first plan gives that task out again."""
    import sqlite3

    assert holding, "nobody held a member at the kill"

    store = tmp_path / "fw.db"
    with sqlite3.connect(store) as db:
        plans_before = db.execute("SELECT COUNT(*) FROM plans").fetchone()[0]
        last = json.loads(db.execute("SELECT plan_json FROM plans ORDER BY id DESC LIMIT 1").fetchone()[0])
    tasks = {r: [a["component_id"] for a in last["assignments"] if r in a["robots"]] for r in holding}
    picked = {r: peers.grips(r)[-1] for r in holding}  # its last gripper change before the kill
    again = Boot(tmp_path, {"extra": peers.line, "top": True, "part": "cobots"})
    try:
        again.url()
        end = time.monotonic() + 60
        first: dict[str, Any] = {}
        while len(first) < len(holding):
            assert time.monotonic() < end, f"not put back: {first}, {again.log.read_text()[-2000:]}"
            for robot in holding:
                after = [g for g in peers.grips(robot) if g[0] > picked[robot][0]]
                if after:
                    first[robot] = after[0]
            time.sleep(0.05)
        for robot, (_, closes, pose) in first.items():
            assert picked[robot][1] and not closes, (robot, picked[robot], first[robot])  # an open, first
            assert max(abs(a - b) for a, b in zip(pose, picked[robot][2], strict=True)) < peers.same_pose, \
                (robot, picked[robot], first[robot])
        print(f"{peers.kind}: after the restart, put back where picked: " + ", ".join(
            f"{r} at {[round(v, 4) for v in first[r][2]]}" for r in holding))
        again.stop()
    finally:
        if again.proc.poll() is None:
            again.proc.kill()
        again.proc.wait(timeout=30)
    with sqlite3.connect(store) as db:
        row = db.execute("SELECT plan_json FROM plans ORDER BY id LIMIT 1 OFFSET ?",
                         (plans_before,)).fetchone()
    planned = {a["component_id"]: a["robots"] for a in json.loads(row[0])["assignments"]}
    for robot in holding:  # the first plan after the restart gives the interrupted task out
        assert all(cid in planned for cid in tasks[robot]), (tasks, planned)


def test_an_arm_left_powered_off_waits_for_the_crews_acknowledgement(tmp_path: Path) -> None:
    """The other kind of start: nobody powered the arms on at the pendant. The service never
    powers them on or releases their brakes by itself, /health says why, a request without
    the crew's PIN changes nothing, and the crew's `power_on` (PIN) is what lets them work."""
    pytest.importorskip("rtde_control")
    import httpx

    peers = URPeers(standalone=True, powered=False)
    boot = Boot(tmp_path, {"extra": peers.line, "top": True, "part": "cobots", "pin": PIN})
    try:
        url = boot.url()
        with httpx.Client(base_url=url, timeout=10, trust_env=False) as client:
            end = time.monotonic() + 30
            while "POWER_OFF" not in json.dumps(client.get("/health").json()):
                assert time.monotonic() < end, client.get("/health").text[-2000:]
                time.sleep(0.2)
            time.sleep(2.0)  # the service's retries in between change nothing
            states = {r: peers._state(r) or {} for r in ROBOTS}
            assert all(s.get("robot_mode") == "POWER_OFF" and not s.get("moving") for s in states.values()), states
            ack = {"target": "cobot_1", "action": "power_on"}
            assert client.post("/v1/acknowledge", json=ack).status_code == 401
            assert client.post("/v1/acknowledge", json=ack, headers={"X-Crew-PIN": "000000"}).status_code == 401
            assert (peers._state("cobot_1") or {}).get("robot_mode") == "POWER_OFF"
            for robot in ROBOTS:  # the crew, standing at the cell, acknowledges each arm
                done = client.post("/v1/acknowledge", json={"target": robot, "action": "power_on"},
                                   headers={"X-Crew-PIN": PIN})
                assert done.status_code == 200, done.text
            assert all((peers._state(r) or {}).get("robot_mode") == "RUNNING" for r in ROBOTS)
            end = time.monotonic() + 60
            while not any(peers.moving(r) for r in ROBOTS):  # now the plan runs
                assert time.monotonic() < end and boot.proc.poll() is None, boot.log.read_text()[-2000:]
                time.sleep(0.05)
        boot.stop()
    finally:
        if boot.proc.poll() is None:
            boot.proc.kill()
        boot.proc.wait(timeout=30)
        peers.close()
    import sqlite3

    with sqlite3.connect(tmp_path / "fw.db") as db:  # each acknowledgement stored, with who
        acks = [json.loads(row[0]) for row in db.execute("SELECT data_json FROM events WHERE kind = 'acknowledge'")]
    assert sorted(a.get("target") for a in acks) == list(ROBOTS) and all(a.get("ok") and a.get("who") for a in acks), acks
