"""The driver contract for a CANopen gantry of four CiA 402 drives, its drive twin in another process."""

from __future__ import annotations

from tests.drivers.canopen_rig import CanopenRig
from tests.execution.contract import CobotContract


class TestCanopenGantry(CobotContract):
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
        rig.driver.acknowledge("enable", "test")
        assert all(a.node.tpdo[1].trans_type == 1 for a in rig.driver.axes)  # synchronous, as the box mapped
        handle = rig.driver.start(Motion("move", "stud_1", TARGET))
        assert rig.wait_for(lambda: rig.driver.poll(handle).state is not MotionState.RUNNING, 3.0)
        assert rig.driver.poll(handle).state is MotionState.SUCCEEDED, rig.driver.poll(handle)
    finally:
        rig.close()
