"""People in the loop: someone over the frame blocks the members near them until they leave."""

from __future__ import annotations

from appliance.execution.people import PeopleTracker
from appliance.perception.people import people_boxes
from appliance.planning.capability import Region
from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.state.store import Store
from tests.fixtures.reference_frame import provisional_design
from tests.service.conftest import make_config
from tests.service.stages import TruthEstimator, build_test_services

PERSON = [0.0, 20.0, 30.0, 80.0]  # leaning over the west end of the frame, design inches


class PersonAtTheWestEnd(TruthEstimator):
    """The table's truth, plus a person over the frame's west end in cycles [arrive, leave)."""

    def __init__(self, design, arrive: int, leave: int) -> None:
        super().__init__(design)
        self.arrive, self.leave = arrive, leave

    def estimate(self, frame):
        estimate = super().estimate(frame)
        here = self.arrive <= self.calls < self.leave
        estimate.people = [PERSON] if here else []
        return estimate


def test_a_person_over_the_frame_blocks_the_tasks_there_until_they_leave(tmp_path) -> None:
    config = make_config(tmp_path)
    design = provisional_design()
    store = Store(config.service.store)
    services = build_test_services(config, design)
    boxes = {c.component_id: c.geometry.bounding_box for c in design.components}
    services.estimator = PersonAtTheWestEnd(design, arrive=4, leave=40)
    services.executor.people = PeopleTracker(boxes, hold_cycles=1)
    loop = ServiceLoop(config.service, store, services,
                       store.add_design(design.model_dump(mode="json"), "test"), VirtualLed())
    near = {c for c, b in boxes.items()
            if Region(*PERSON).overlaps(b, config.team.person_clearance_in)}
    drivers = services.executor.drivers
    started_near_while_there: list[str] = []
    for cycle in range(1, 200):
        before = {n: len(d.history) for n, d in drivers.items()}
        loop.cycle()
        if 5 <= cycle < 40:
            for name, d in drivers.items():
                started_near_while_there += [m.component_id for w, m in d.history[before[name]:]
                                             if w == "start" and m.kind == "move"
                                             and m.component_id in near]
            if cycle > 6 and loop.plan is not None:
                assert not near & set(loop.plan.assignments), "a blocked member was planned"
                assert any(why == "person in zone" for why in loop.plan.infeasible.values())
        if loop.done:
            break
    assert near, "the person stands over some members"
    assert started_near_while_there == []
    assert loop.done, "after the person left, the robots built the rest"
    assert near <= loop.installed


def test_what_stands_still_from_the_start_is_scene_not_a_person() -> None:
    boxes = {"stud_1": [0.0, 0.0, 2.0, 90.0], "stud_2": [100.0, 0.0, 102.0, 90.0]}
    tracker = PeopleTracker(boxes, hold_cycles=0, baseline_frames=2)
    bucket = [99.0, 40.0, 104.0, 45.0]
    assert tracker.update([bucket]) == [] or tracker.frames <= 2
    tracker.update([bucket])
    assert tracker.update([bucket]) == []  # the bucket was there from the start
    arm = [-1.0, 10.0, 3.0, 20.0]
    assert tracker.update([bucket, arm]) == [Region(*arm)]  # a person arrived: their own box
    assert tracker.update([bucket]) == []  # gone (hold 0)
    assert tracker.update(None) == [] and tracker.update([arm], robots_at=["stud_1"]) == []


def test_perception_sees_a_crew_member_leaning_over_the_frame_and_nobody_on_an_empty_table() -> None:
    from appliance.perception.pipeline import perceive
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import SceneSpec
    from appliance.workcell import load_workcell

    design, workcell = provisional_design(), load_workcell()
    workcell.camera = workcell.camera.model_copy(  # half resolution: the same 4 px/in raster
        update={"width": 640, "height": 360, "fx": 320.0, "fy": 320.0, "cx": 320.0, "cy": 180.0})
    ids = design.ids()
    empty = perceive(render_frame(design, ids, SceneSpec(setting="indoor", seed=1), workcell), design)
    crew = perceive(render_frame(design, ids, SceneSpec(setting="indoor", people=2, seed=1),
                                 workcell), design)
    assert empty.people == []
    assert crew.people, "the leaning crew member's arms are above the frame"
    x0, y0, x1, y1 = design.extent()
    for bx0, by0, bx1, by1 in crew.people:  # reaching in from a long edge of the table
        assert bx1 >= x0 - 15 and bx0 <= x1 + 15 and (by0 <= y0 + 15 or by1 >= y1 - 15)


def test_people_boxes_come_from_the_height_surface_well_above_the_tops() -> None:
    import numpy as np

    from appliance.perception import geometry as geo

    raster = geo.DesignRaster.around((0.0, 0.0, 100.0, 50.0), 0.0, 2.0)
    surface = np.full((raster.height, raster.width), 0.03)
    surface[10:20, 40:50] = 0.5  # an arm, 5 x 5 in, half a metre up
    surface[30:31, 10:11] = 0.5  # one noisy pixel
    boxes = people_boxes(surface, raster, [0.038])
    assert boxes == [[20.0, 40.0, 25.0, 45.0]]  # rows 10-20 are y 45-40 (raster y runs down)


def test_a_box_wholly_in_a_working_robots_sweep_is_its_own_arm_a_box_reaching_out_is_a_person() -> None:
    sweep = {("cobot_1", "stud_1"): [[(0.0, -30.0), (40.0, -30.0), (40.0, 90.0), (0.0, 90.0)]]}
    tracker = PeopleTracker({"stud_1": [0.0, 0.0, 2.0, 90.0]}, hold_cycles=0, baseline_frames=0,
                            sweep=lambda robot, cid: sweep.get((robot, cid), []))
    arm = [5.0, -20.0, 20.0, 40.0]
    person = [30.0, -20.0, 60.0, 30.0]
    assert tracker.update([arm, person], robots_at={"cobot_1": "stud_1", "cobot_2": None}) == [
        Region(*person)]
    assert tracker.update([arm], robots_at={"cobot_1": None}) == [Region(*arm)]  # idle: a person


def test_a_visit_must_leave_after_it_arrives() -> None:
    import pytest
    from pydantic import ValidationError

    from appliance.camera.settings import SimVisit

    with pytest.raises(ValidationError, match="leave"):
        SimVisit(arrive=5, leave=5, at_in=(10.0, 10.0))
