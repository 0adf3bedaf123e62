"""The driver contract run against the virtual cobot shipped in the package."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from appliance.execution.settings import ActionDurations
from appliance.execution.virtual import VirtualCobot
from tests.execution.contract import CobotContract


@dataclass
class VirtualRig:
    """A virtual cobot on a stepped clock; the cobot is its own far side."""

    now: float = 0.0
    heartbeat_s: float = 0.1
    driver: VirtualCobot = field(init=False)

    def __post_init__(self) -> None:
        self.driver = VirtualCobot("r", ActionDurations(move=1.0, pick=1.0, install=1.0),
                                   clock=lambda: self.now)
        self.driver.connect()

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        end = self.now + timeout_s
        while not predicate():
            if self.now >= end:
                return False
            self.now += 0.05
        return True

    def inject(self, kind: str) -> None:
        self.driver.inject(kind)

    def peer_moving(self) -> bool:
        return self.driver.moving()

    def peer_target(self) -> list[float] | None:
        starts = [m for what, m in self.driver.history if what == "start"]
        return starts[-1].target.as_list() if starts else None

    def close(self) -> None:
        pass


class TestVirtualCobot(CobotContract):
    def make_rig(self) -> VirtualRig:
        return VirtualRig()
