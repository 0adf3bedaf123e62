"""The cobot driver contract run against the UR driver: ur-rtde talking to an emulator process."""

from __future__ import annotations

import pytest

from tests.drivers.ur.rig import EmulatorProcess, URRig
from tests.execution.contract import CobotContract

pytest.importorskip("rtde_control")


class TestURCobot(CobotContract):
    motion_s = 3.0

    @pytest.fixture(autouse=True)
    def _emulator(self, emulator: EmulatorProcess) -> None:
        self.emu = emulator

    def make_rig(self) -> URRig:
        return URRig(self.emu)
