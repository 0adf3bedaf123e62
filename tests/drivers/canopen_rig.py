"""A CANopen driver and its CiA 402 twin on an in-process python-can virtual bus."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable

import canopen

from appliance.execution.settings import ActionDurations, CanopenSettings
from drivers.cobots.canopen.driver import CanopenCobot
from drivers.cobots.canopen.network import eds_path
from drivers.cobots.canopen.twin import ArmTwin

_channels = itertools.count()


def wait_for(predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Poll predicate every 5 ms until it holds or the time is up."""
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


class CanopenRig:
    """Twins on their own Network (the robots' side), drivers on the box's."""

    def __init__(self, names: tuple[str, ...] = ("r",), heartbeat_ms: int = 100,
                 speed_mps: float = 1.0, connect: bool = True, box_timeout_ms: int = 500,
                 durations: float = 2.0) -> None:
        self.channel = f"fw-test-{next(_channels)}"
        self.heartbeat_s = heartbeat_ms / 1000
        self.settings = CanopenSettings(interface="virtual", channel=self.channel,
                                        heartbeat_ms=heartbeat_ms, sdo_timeout_s=1.0)
        self.settings = self.settings.model_copy(update={"box_timeout_ms": box_timeout_ms})
        self.nets: dict[str, canopen.Network] = {}  # each robot on its own cable
        for name in names:
            net = canopen.Network()
            net.NOTIFIER_CYCLE = 0.05
            net.connect(interface="virtual", channel=self.channel)
            self.nets[name] = net
        self.twins = {n: ArmTwin(i + 1, eds_path("framewright-arm"), self.nets[n], speed_mps,
                                 reach_m=0.0) for i, n in enumerate(names)}
        self.drivers = {n: CanopenCobot(n, i + 1, self.settings,
                                        ActionDurations(move=durations, pick=durations,
                                                        install=durations, co_pick=durations,
                                                        co_install=durations, release=durations,
                                                        put_back=durations, retreat=durations))
                        for i, n in enumerate(names)}
        if connect:
            for d in self.drivers.values():
                d.connect(2.0)
        self.driver = self.drivers[names[0]]
        self.twin = self.twins[names[0]]

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        return wait_for(predicate, timeout_s)

    def inject(self, kind: str) -> None:
        self.twin.inject(kind)

    def peer_moving(self) -> bool:
        return self.twin.moving

    def peer_target(self) -> list[float] | None:
        return self.twin.target

    def unplug(self, name: str) -> None:
        """Pull one robot's cable: its twin no longer hears or reaches the bus."""
        self.twins[name].silent = True
        self.nets[name].disconnect()

    def close(self) -> None:
        for d in self.drivers.values():
            d.close()
        for name, t in self.twins.items():
            t.close()
            if self.nets[name].bus is not None:
                self.nets[name].disconnect()
