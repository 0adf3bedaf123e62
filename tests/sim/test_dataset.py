"""Datasets: the paper's shape, valid build orders, human removals, determinism, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from appliance.camera.frame import read_frame_dir
from appliance.cli import main
from appliance.design.model import save_design
from appliance.sim.buildorder import is_valid_state, random_build_order, removal_state
from appliance.sim.dataset import make_dataset, plan_dataset
from tests.sim.test_render import reference_design


@pytest.fixture(scope="module")
def design():
    return reference_design()


def test_plan_has_the_papers_shape_300_frames_200_indoor_half_cluttered_100_outdoor(design):
    plan = plan_dataset(design, 200, 100, seed=0)
    assert len(plan) == 300
    indoor = [p for p in plan if p["setting"] == "indoor"]
    outdoor = [p for p in plan if p["setting"] == "outdoor"]
    assert len(indoor) == 200 and len(outdoor) == 100
    assert sum(p["clutter"] for p in indoor) == 100
    assert not any(p["clutter"] or p["people"] for p in outdoor)
    assert any(p["people"] for p in indoor if p["clutter"])
    assert len({p["name"] for p in plan}) == 300


def test_states_come_from_valid_build_orders_and_from_human_removals(design):
    plan = plan_dataset(design, 200, 100, seed=1)
    origins = {p["origin"] for p in plan}
    assert origins == {"build", "removal"}
    for p in plan:
        if p["origin"] == "build":
            assert is_valid_state(design, set(p["installed"]))
    removals = [p for p in plan if p["origin"] == "removal"]
    assert any(not is_valid_state(design, set(p["installed"])) for p in removals)
    sizes = {len(p["installed"]) for p in plan}
    assert 0 in sizes or 1 in sizes
    assert len(design.ids()) in sizes or len(design.ids()) - 1 in sizes


def test_build_order_puts_every_prerequisite_first(design):
    rng = np.random.default_rng(0)
    for _ in range(20):
        order = random_build_order(design, rng)
        assert sorted(order) == sorted(design.ids())
        seen: set[str] = set()
        by_id = design.by_id()
        for cid in order:
            assert set(by_id[cid].prerequisites) <= seen
            seen.add(cid)


def test_removal_takes_out_some_of_a_built_state(design):
    rng = np.random.default_rng(4)
    for _ in range(20):
        state = removal_state(design, rng)
        assert len(state) < len(design.ids())


def test_plan_is_deterministic_per_seed(design):
    assert plan_dataset(design, 20, 10, seed=3) == plan_dataset(design, 20, 10, seed=3)
    assert plan_dataset(design, 20, 10, seed=3) != plan_dataset(design, 20, 10, seed=4)


def test_dataset_folders_are_frames_with_truth(design, tmp_path):
    plan = make_dataset(design, tmp_path, indoor=2, outdoor=1, seed=0)
    folders = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert [f.name for f in folders] == [p["name"] for p in plan]
    assert [f.name.split("_", 1)[1] for f in folders] == ["indoor_clean", "indoor_cluttered", "outdoor_clean"]
    for folder, item in zip(folders, plan, strict=True):
        frame = read_frame_dir(folder)
        assert frame.color.shape == (720, 1280, 3)
        assert frame.truth["installed"] == [c for c in design.ids() if c in set(item["installed"])]
        assert set(frame.truth["visible"]) == set(item["installed"])
        assert frame.truth["setting"] == item["setting"]
        # the site's view: camera.json is not the true pose, members lie a little off
        assert frame.truth["pose_source"] in ("nominal", "stale", "bumped")
        assert np.abs(frame.camera.T() - np.asarray(frame.truth["T_camera_design"])).max() > 1e-4
        assert set(frame.truth["placement"]) == set(item["installed"])
        # the crew's error sometimes lays a board past the site's tolerance: truth says which
        placement = frame.truth["placement"]
        assert frame.truth["misplaced"] == [c for c in frame.truth["installed"] if placement[c]["misplaced"]]
        assert all(frame.truth["status"][c] == "misplaced" for c in frame.truth["misplaced"])
    index = json.loads((tmp_path / "dataset.json").read_text())
    assert len(index["frames"]) == 3


def test_cli_renders_one_frame_and_rejects_unknown_ids(design, tmp_path, capsys):
    comps = tmp_path / "components.json"
    save_design(design, comps)
    out = tmp_path / "f"
    assert main(["sim", "render", "--design", str(comps), "--installed", "bottom_plate,stud_1",
                 "--out", str(out), "--ideal", "--json"]) == 0
    truth = json.loads(capsys.readouterr().out)
    assert truth["installed"] == ["bottom_plate", "stud_1"]
    assert read_frame_dir(out).depth[360, 640] == 3800
    assert main(["sim", "render", "--design", str(comps), "--installed", "nope", "--out",
                 str(out)]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["sim", "render", "--design", str(tmp_path / "missing.json"), "--out",
                 str(out)]) == 2


def test_site_conditions_mix_pose_sources_and_covered_markers(design):
    from appliance.sim.dataset import site_conditions
    from appliance.sim.scene import SceneSpec

    rng = np.random.default_rng(0)
    drawn = [site_conditions(SceneSpec(), [0, 1, 2, 3, 4, 5], "cluttered", rng) for _ in range(200)]
    sources = [s for _, s in drawn]
    assert {"nominal", "stale", "bumped"} == set(sources)
    covered = [len(scene.covers) for scene, _ in drawn]
    assert 0.25 < np.mean([c > 0 for c in covered]) < 0.55 and max(covered) >= 3
    assert all(scene.placement.crew for scene, _ in drawn)
