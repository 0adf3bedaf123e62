"""The cobot driver contract run against the UR driver: ur-rtde talking to an emulator process."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.drivers.ur.rig import NEAR_TARGET_Q, EmulatorProcess, URRig, spawn_emulator
from tests.execution.contract import CobotContract

pytest.importorskip("rtde_control")


@pytest.fixture(scope="module")
def emulator() -> Iterator[EmulatorProcess]:
    emu = spawn_emulator("--unlock-delay", "0.2", "--home-q", *map(str, NEAR_TARGET_Q))
    yield emu
    emu.close()


class TestURCobot(CobotContract):
    motion_s = 3.0

    @pytest.fixture(autouse=True)
    def _emulator(self, emulator: EmulatorProcess) -> None:
        self.emu = emulator

    def make_rig(self) -> URRig:
        return URRig(self.emu)
