"""The driver contract against a CiA 402 twin (canopen LocalNode with the shipped EDS)."""

from __future__ import annotations

from tests.drivers.canopen_rig import CanopenRig
from tests.execution.contract import CobotContract


class TestCanopenCobot(CobotContract):
    motion_s = 3.0

    def make_rig(self) -> CanopenRig:
        return CanopenRig()
