"""Three robots of one kind for the live loop, and what their own side (the peer) saw.

`canopen`: gantries of CiA 402 drives, each robot's drive twin (LocalNodes, shipped EDS) in its
own process on the loopback CAN bridge. `ur`: ur-rtde against three emulator processes on their
own loopback addresses. The loop drives them through `execution` settings, as a site would.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Protocol

from appliance.execution.settings import ActionDurations, ExecutionSettings, LivenessSettings

ROBOTS = ("cobot_1", "cobot_2", "cobot_3")
#: the faults of issue 12, per kind: what the robot's own side does
FAULTS = ("heartbeat", "stop", "drop")
LIVENESS = LivenessSettings(sync_timeout=2.0, motion_timeout_factor=3.0)
BOX_TIMEOUT_MS = 3000  # the CANopen drives' consumer heartbeat time for the box (1016h)


@dataclass(frozen=True)
class Grip:
    """The gripper closing or opening, as the robot's own side recorded it (its clock)."""

    t: float
    closed: bool
    at: tuple[float, ...]  # where (x, y, z in the robot's base frame, m)


class Cell(Protocol):
    """The robots' side of a cell under test."""

    kind: str
    execution: ExecutionSettings
    lost_within_s: float  # how soon the box must see a silent robot as lost
    stops_within_s: float  # how soon a robot that lost the box stops by itself (its own watchdog), + slack

    def inject(self, robot: str, fault: str) -> None: ...
    def moving(self, robot: str) -> bool: ...
    def grips(self, robot: str) -> list[Grip]: ...
    def stopped_why(self, robot: str) -> str: ...
    def close(self) -> None: ...


class CanopenCell:
    """Gantries of CiA 402 drives, each robot's drive twin in its own process, on the loopback bus."""

    kind = "canopen"

    def __init__(self, robots: tuple[str, ...] = ROBOTS) -> None:
        from tests.drivers.canopen_rig import CanopenRig, fast_gantry

        # the box's heartbeat every 200 ms (the site default); the drives' 1016h consumer time is
        # 3 s, not the site's 1 s: a loaded 2-core CI box stalls this process's heartbeat thread
        # for over a second, and a drive faulting 8130h then is no fault the test made
        self.rig = CanopenRig(robots={r: fast_gantry(10 * (i + 1)) for i, r in enumerate(robots)},
                              heartbeat_ms=200, connect=False, box_timeout_ms=BOX_TIMEOUT_MS)
        self.lost_within_s = 2 * self.rig.heartbeat_s + 0.2  # two periods, plus scheduling slack
        self.stops_within_s = BOX_TIMEOUT_MS / 1000 + 1.0  # a silent drive faults 8130h by itself
        self.execution = ExecutionSettings(
            driver="canopen", canopen=self.rig.settings, liveness=LIVENESS,
            durations_s=ActionDurations(move=1.0, pick=1.0, install=1.0, co_pick=1.0,
                                        co_install=1.0, release=1.0, put_back=1.0, retreat=1.0))

    def attend(self, loop: Any) -> None:
        """The crew enables drives the box found switched off (connect enables nothing), through
        the loop as the status page does."""
        from drivers.cobots.canopen.driver import CobotNotReadyError

        for name, driver in loop.services.executor.executor.drivers.items():
            status = driver.status()
            if isinstance(status.error, CobotNotReadyError) and "'enable'" in status.why:
                loop.acknowledge(name, "enable", "crew:test")

    def inject(self, robot: str, fault: str) -> None:
        """heartbeat / drop: the drives go silent (cable cut); stop: a drive fault (EMCY 5530h)."""
        self.rig.inject({"heartbeat": "lost", "stop": "fault", "drop": "lost"}[fault], robot)

    def moving(self, robot: str) -> bool:
        return self.rig.peer_moving(robot)

    def grips(self, robot: str) -> list[Grip]:
        """The gripper output switching, at the drives' own positions then."""
        return [Grip(t, closed, tuple(pose[:3])) for t, closed, pose in self.rig.grips(robot)]

    def stopped_why(self, robot: str) -> str:
        """The drives' own record of stopping (a stop ramp, or a fault)."""
        stops = [e.get("why", "") for e in list(self.rig.twins[robot].events) if e["kind"] in ("stopped", "fault")]
        return stops[-1] if stops else ""

    def close(self) -> None:
        self.rig.close()


class URCell:
    """ur-rtde against one emulator process per robot (shared by a module's tests, reset each time)."""

    kind = "ur"

    def __init__(self, emulators: dict[str, Any]) -> None:
        from tests.drivers.ur.rig import FAST

        self.emulators = emulators
        settings = FAST.model_copy(update={"speed_l": 3.0, "accel_l": 15.0, "speed_j": 3.0,
                                           "accel_j": 15.0, "grip_s": 0.2, "gripper_input": None,
                                           "lost_after_s": 1.0})  # a loaded 2-core box stalls 0.9 s
        self.lost_within_s = settings.lost_after_s + 0.4
        self.stops_within_s = 3.0  # the emulator's own watchdog
        self.execution = ExecutionSettings.model_validate({
            "driver": "ur", "ur": settings.model_dump(), "liveness": LIVENESS.model_dump(),
            "robots": {r: {"host": e.host} for r, e in emulators.items()}})
        for emu in emulators.values():
            emu("reset")

    def inject(self, robot: str, fault: str) -> None:
        """heartbeat: the controller goes quiet (cable pulled, no FIN); stop: a protective stop;
        drop: every connection cut and refused for 3 s."""
        self.emulators[robot]({"heartbeat": "silence 3", "stop": "protective_stop",
                               "drop": "drop 3"}[fault])

    def _state(self, robot: str) -> dict[str, Any]:
        return self.emulators[robot]("state")

    def moving(self, robot: str) -> bool:
        return bool(self._state(robot)["moving"])

    def grips(self, robot: str) -> list[Grip]:
        """The gripper's tool output switching, at the controller's own TCP."""
        out = []
        for event in self._state(robot)["events"]:
            found = re.match(r"tool_digital_output mask \S+ value (\S+) at \[(.*)\]", event["detail"])
            if event["what"] == "digital output" and found:
                out.append(Grip(event["t"], bool(int(found[1], 16) & 1),
                                tuple(float(v) for v in found[2].split(","))))
        return out

    def stopped_why(self, robot: str) -> str:
        """The controller's record of ending the program (watchdog, protective stop)."""
        stops = [e["detail"] for e in self._state(robot)["events"] if e["what"] == "program stopped"]
        return stops[-1] if stops else ""

    def close(self) -> None:
        for emu in self.emulators.values():
            emu("reset")


def spawn_emulators(robots: tuple[str, ...] = ROBOTS) -> dict[str, Any]:
    """One powered UR emulator process per robot, started together."""
    from tests.drivers.ur.rig import spawn_emulator

    def one(_: str) -> Any:
        return spawn_emulator("--powered", "--reach-any", "--unlock-delay", "1.0")

    with ThreadPoolExecutor(len(robots)) as pool:
        return dict(zip(robots, pool.map(one, robots), strict=True))


def wait_until(step: Callable[[], None], predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Run `step` (one loop cycle) until predicate holds or the time is up."""
    import time

    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        step()
    return True
