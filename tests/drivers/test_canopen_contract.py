"""The driver contract against a CiA 402 twin (canopen LocalNode with the shipped EDS)."""

from __future__ import annotations

from tests.drivers.canopen_rig import CanopenRig
from tests.execution.contract import CobotContract


class TestCanopenCobot(CobotContract):
    motion_s = 3.0

    def make_rig(self) -> CanopenRig:
        return CanopenRig()


def test_with_sync_the_status_comes_on_sync_and_a_motion_still_completes() -> None:
    from appliance.execution.driver import Motion, MotionState
    from tests.execution.contract import TARGET

    rig = CanopenRig(connect=False)
    rig.driver.settings = rig.settings.model_copy(update={"sync_period_ms": 20})
    try:
        rig.driver.connect(3.0)
        assert rig.twin.node.tpdo[1].trans_type == 1  # synchronous TPDO, as mapped by the box
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(lambda: rig.driver.poll(handle).state is not MotionState.RUNNING, 3.0)
        assert rig.driver.poll(handle).state is MotionState.SUCCEEDED
    finally:
        rig.close()
