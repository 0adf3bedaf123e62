"""The action model: task cycles, what a cancel costs, and the executor keeping to it."""

from __future__ import annotations

import pytest

from appliance.execution.executor import Executor
from appliance.execution.settings import ActionDurations, ExecutionSettings
from appliance.execution.virtual import VirtualCobot
from appliance.planning.actions import ActionModel
from appliance.planning.planner import Plan
from tests.fixtures.reference_frame import provisional_design


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _executor(robots: tuple[str, ...] = ("cobot_1", "cobot_2")) -> tuple[Executor, dict[str, VirtualCobot], Clock]:
    clock = Clock()
    drivers = {r: VirtualCobot(r, ActionDurations(), clock=clock) for r in robots}
    return Executor(drivers, provisional_design()), drivers, clock


def _plan(assign: dict[str, set[str]]) -> Plan:
    return Plan(0, {c: frozenset(r) for c, r in assign.items()}, {c: i for i, c in enumerate(assign)},
                frozenset(assign))


def _starts(driver: VirtualCobot) -> list[tuple[str, str]]:
    return [(m.kind, m.component_id) for what, m in driver.history if what == "start"]


def test_task_cycles_round_each_motion_up_to_whole_cycles() -> None:
    model = ActionModel(ActionDurations(move=1.5, pick=1, install=2, co_pick=0.4, co_install=1))
    assert model.task_cycles(False) == 2 + 1 + 2
    assert model.task_cycles(True) == 2 + 1 + 1
    assert model.approach_cycles() == 3


def test_a_robot_holds_the_member_from_pick_until_install_ends() -> None:
    assert not ActionModel.holding([])
    assert not ActionModel.holding(["move"])
    assert ActionModel.holding(["move", "pick"])
    assert ActionModel.holding(["move", "co_pick"])
    assert ActionModel.holding(["move", "co_pick", "co_install"])  # placed, not yet let go
    assert not ActionModel.holding(["move", "pick", "install"])
    assert not ActionModel.holding(["move", "co_pick", "co_install", "release"])


def test_cancel_cost_is_the_work_spent_plus_put_back_and_retreat_when_holding() -> None:
    model = ActionModel(ActionDurations(put_back=2, retreat=1))
    assert model.cancel_cost(1, holding=False) == 1
    assert model.cancel_cost(2, holding=True) == 2 + 3
    assert model.recovery(True, placed=True) == ("release", "retreat")
    assert "3 cycles on Put-Back + Retreat" in model.summary()


def test_a_zero_length_release_adds_no_cycle_to_a_cooperative_task() -> None:
    assert ActionModel().task_cycles(True) == 3
    assert ActionModel(ActionDurations(release=0.5)).task_cycles(True) == 4


def test_unknown_motion_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown motion kind"):
        ActionDurations().of("teleport")


def test_live_durations_in_seconds_include_the_recovery() -> None:
    live = ExecutionSettings().durations_s
    assert live.put_back > 0 and live.retreat > 0


def test_robot_holding_a_cancelled_member_puts_it_back_before_new_work() -> None:
    executor, drivers, clock = _executor()
    executor.update(_plan({"stud_1": {"cobot_1"}}))
    for _ in range(3):  # Move and Pick done, Install running: cobot_1 holds stud_1
        executor.tick()
        clock.now += 1
    report = executor.update(_plan({"stud_2": {"cobot_1"}}))
    assert report.cancelled == ["stud_1"] and executor.recoveries == [("cobot_1", "stud_1")]
    done = []
    for _ in range(5):  # Put-Back and Retreat (cycles 3, 4), then stud_2 from cycle 5
        done.extend(c.component_id for c in executor.tick().completed)
        clock.now += 1
    assert _starts(drivers["cobot_1"]) == [
        ("move", "stud_1"), ("pick", "stud_1"), ("install", "stud_1"),
        *((k, "stud_1") for k in ActionModel().recovery(holding=True)),
        ("move", "stud_2"), ("pick", "stud_2"), ("install", "stud_2"),
    ]
    assert done == []  # stud_2's Install ends at cycle 8
    assert [c.component_id for c in executor.tick().completed] == ["stud_2"]
    assert not executor.queues["cobot_1"].recovering()


def test_robot_still_moving_loses_only_its_progress() -> None:
    executor, drivers, clock = _executor()
    executor.update(_plan({"stud_1": {"cobot_1"}}))
    executor.tick()  # Move running
    report = executor.update(_plan({"stud_1": {"cobot_2"}}))
    assert report.cancelled == ["stud_1"] and executor.recoveries == []
    kinds = [k for k, _ in _starts(drivers["cobot_1"])]
    assert "put_back" not in kinds and executor.queues["cobot_1"].children == []


def test_only_coalition_members_that_grasped_the_member_recover() -> None:
    executor, drivers, clock = _executor()
    drivers["cobot_2"].durations = ActionDurations(move=3)
    executor.update(_plan({"bottom_plate": {"cobot_1", "cobot_2"}}))
    for _ in range(3):  # cobot_1 at the sync point holding; cobot_2 still moving
        executor.tick()
        clock.now += 1
    executor.update(_plan({}))
    assert executor.recoveries == [("cobot_1", "bottom_plate")]
    assert executor.queues["cobot_1"].recovering() and not executor.queues["cobot_2"].recovering()


def test_every_phase_of_an_interrupted_task_has_its_recovery() -> None:
    stop = ActionModel.interrupted
    assert stop([], "move") == ()  # on its way to the stock: it just stops
    assert stop(["move"], "pick") == ("release", "retreat")  # grasp cut short: let go at the stock
    assert stop(["move"], "co_pick") == ("release", "retreat")
    assert stop(["move", "pick"], "install") == ("put_back", "retreat")  # carrying or placing it
    assert stop(["move", "co_pick"], None) == ("put_back", "retreat")  # waiting at the lift barrier
    assert stop(["move", "co_pick", "co_install"], None) == ("release", "retreat")  # its end placed
    model = ActionModel(ActionDurations(release=0.5, retreat=2, put_back=3))
    assert model.cancel_cost(1, holding=False, grasping=True) == 1 + 1 + 2
    assert "3 cycles on Let-go + Retreat" in model.summary()


def test_robot_interrupted_while_grasping_lets_go_at_the_stock_and_retreats() -> None:
    from appliance.execution.targets import Targets, robot_bases
    from appliance.planning.settings import load_team

    clock = Clock()
    design = provisional_design()
    drivers = {r: VirtualCobot(r, ActionDurations(pick=2), clock=clock) for r in ("cobot_1", "cobot_2")}
    targets = Targets(design, robot_bases(load_team("homogeneous"), ExecutionSettings(), design))
    executor = Executor(drivers, design, targets, clock)
    executor.update(_plan({"stud_1": {"cobot_1"}}))
    for _ in range(2):  # Move done, Pick running
        executor.tick()
        clock.now += 1
    executor.update(_plan({"stud_1": {"cobot_2"}}))  # reassigned mid-grasp
    assert executor.recoveries == [("cobot_1", "stud_1")]
    for _ in range(3):
        executor.tick()
        clock.now += 1
    starts = [m for w, m in drivers["cobot_1"].history if w == "start"]
    assert [m.kind for m in starts] == ["move", "pick", *ActionModel.interrupted(["move"], "pick")]
    let_go = starts[2]
    assert let_go.target == starts[1].target and let_go.grip == "open"  # at the pick pose
    assert not executor.queues["cobot_1"].recovering() and drivers["cobot_1"].holding is None


def test_executor_tells_the_planner_how_many_cycles_each_robot_still_needs() -> None:
    executor, drivers, clock = _executor()
    model = ActionModel()
    executor.update(_plan({"stud_1": {"cobot_1"}, "bottom_plate": {"cobot_2"}}))
    assert executor.working(model) == {}
    executor.tick()  # Move running on both
    clock.now += 1
    assert executor.working(model) == {"cobot_1": ("stud_1", 3.0), "cobot_2": ("bottom_plate", 3.0)}
    executor.tick()  # Move done, Pick running
    assert executor.working(model)["cobot_1"] == ("stud_1", 2.0)


def _preempt_plan(assign: dict[str, set[str]], order: dict[str, int], preempt: bool) -> Plan:
    return Plan(1, {c: frozenset(r) for c, r in assign.items()}, order, frozenset(assign),
                preempt=preempt)


@pytest.mark.parametrize("preempt", [True, False])
def test_a_robot_travelling_for_a_task_turns_to_a_more_urgent_one_only_when_the_plan_says(preempt: bool) -> None:
    executor, drivers, clock = _executor()
    drivers["cobot_1"].durations = ActionDurations(move=2)  # still on its way at the next cycle
    executor.update(_preempt_plan({"stud_5": {"cobot_1"}}, {"stud_5": 5}, preempt))
    executor.tick()  # Move for stud_5 running
    clock.now += 1
    executor.update(_preempt_plan({"stud_5": {"cobot_1"}, "stud_1": {"cobot_1"}},
                                  {"stud_5": 5, "stud_1": 1}, preempt))
    executor.tick()
    clock.now += 1
    starts = _starts(drivers["cobot_1"])
    assert executor.queues["cobot_1"].preempted == (["stud_5"] if preempt else [])
    if preempt:  # the travel is lost, the task stays queued on the same robot
        assert starts == [("move", "stud_5"), ("move", "stud_1")]
        assert ("cancel", "move") in [(w, m.kind) for w, m in drivers["cobot_1"].history]
        assert executor.tasks["stud_5"].ctx.coalition == {"cobot_1"}
    else:
        assert starts == [("move", "stud_5")]


def test_a_robot_travelling_for_a_coalition_task_is_never_turned() -> None:
    executor, drivers, clock = _executor()
    executor.update(_preempt_plan({"stud_5": {"cobot_1"}, "bottom_plate": {"cobot_2", "cobot_1"}},
                                  {"bottom_plate": 0, "stud_5": 5}, True))
    executor.tick()  # both on the plate's Move
    clock.now += 1
    executor.update(_preempt_plan({"stud_5": {"cobot_1"}, "bottom_plate": {"cobot_2", "cobot_1"},
                                   "stud_1": {"cobot_2"}}, {"bottom_plate": 2, "stud_5": 5, "stud_1": 1}, True))
    for _ in range(2):
        executor.tick()
        clock.now += 1
    assert executor.queues["cobot_2"].preempted == [] and executor.queues["cobot_1"].preempted == []
