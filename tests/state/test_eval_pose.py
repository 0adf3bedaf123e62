"""`eval pss` measures what a site gets: each frame's pose solved on its own, refused frames
counted as refused, the calibration line with its bound against the true error."""

from __future__ import annotations

import numpy as np

from appliance.camera.frame import write_frame_dir
from appliance.config import AppConfig
from appliance.sim.dataset import pose_condition
from appliance.sim.render import render_frame
from appliance.sim.scene import MarkerCover, PlacementSpec, random_scene
from appliance.state.evaluate import evaluate, format_table
from tests.sim.test_render import reference_design


def test_eval_solves_every_pose_itself_and_counts_a_refused_frame(tmp_path):
    design = reference_design()
    ids = design.ids()
    hidden = [MarkerCover(marker_id=i, share=1.0) for i in range(6)]
    for name, seed, covers in (("0000_indoor_clean", 71, []), ("0001_indoor_clean", 72, hidden)):
        scene = random_scene(seed, "indoor").model_copy(update=pose_condition(
            "nominal", np.random.default_rng(0)) | {"covers": covers,
                                                    "placement": PlacementSpec(crew=True)})
        write_frame_dir(render_frame(design, ids[:15], scene), tmp_path / name)
    result = evaluate(design, tmp_path, ["geometric"], AppConfig())
    pose = result.pose.as_dict()
    assert pose["sources"] == {"markers": 1} and pose["refused"] == 1
    assert pose["true_error_in"]["max"] <= pose["bound_in"]["max"] < 0.25
    assert result.cells["geometric"]["M+F"]["indoor"].frames == 1
    text = format_table(result)
    assert "refused 1 (not scored)" in text and "true error above the bound: 0" in text
    oracle = evaluate(design, tmp_path, ["geometric"], AppConfig(), pose="oracle")
    assert oracle.cells["geometric"]["M+F"]["indoor"].frames == 2
    assert "upper bound" in format_table(oracle)


def test_a_misplaced_board_is_scored_not_installed_and_counted(tmp_path):
    from appliance.sim.scene import MemberPlacement

    design = reference_design()
    ids = design.ids()
    scene = random_scene(73, "indoor").model_copy(update={"placement": PlacementSpec(
        overrides={"stud_5": MemberPlacement(offset_in=(3.0, 0.0))})})
    frame = render_frame(design, ids, scene)
    assert frame.truth["misplaced"] == ["stud_5"] and "stud_5" in frame.truth["installed"]
    assert frame.truth["status"]["stud_5"] == "misplaced"
    assert frame.truth["status"]["stud_1"] == "installed"
    write_frame_dir(frame, tmp_path / "0000_indoor_clean")
    result = evaluate(design, tmp_path, ["geometric"], AppConfig(), pose="oracle")
    cell = result.cells["geometric"]["M+F"]["indoor"]
    assert cell.false_installed == 0 and cell.accuracy_sum == 1.0
    assert result.misplaced["geometric"] == [1, 1]
    assert "misplaced boards: 1 of 1 reported misplaced" in format_table(result)
