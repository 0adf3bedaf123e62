"""The simulator as a camera, and `framewright record` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from appliance.camera.frame import write_frame_dir
from appliance.camera.registry import open_camera
from appliance.camera.settings import RecordingCamera, SimCamera
from appliance.cli import main
from tests.camera.helpers import POSE, frames
from tests.fixtures.reference_frame import provisional_design


def test_sim_camera_renders_what_installed_source_says_is_built() -> None:
    design = provisional_design()
    built: list[str] = ["bottom_plate"]
    cam = open_camera(SimCamera(seed=3), design=design, installed_source=lambda: built)
    with cam:
        first = cam.read()
        built.append("stud_1")
        second = cam.read()
    assert first.truth is not None and second.truth is not None
    assert first.truth["installed"] == ["bottom_plate"]
    assert sorted(second.truth["installed"]) == ["bottom_plate", "stud_1"]
    assert (first.index, second.index) == (0, 1)
    assert first.depth.shape == (720, 1280) and first.color.shape == (720, 1280, 3)
    assert not np.array_equal(first.depth, second.depth)  # stud_1 now stands on the table


def test_record_from_frame_folders_plays_back_the_same_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    made = frames(3)
    for k, frame in enumerate(made):
        write_frame_dir(frame, tmp_path / "frames" / f"f{k}")
    out = tmp_path / "site.db3"
    assert main(["record", "--out", str(out), "--frames", str(tmp_path / "frames"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 3 and Path(summary["sidecar"]).is_file()
    with open_camera(RecordingCamera(path=out)) as cam:
        got = [cam.read() for _ in range(3)]
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(made, got, strict=True))
    assert got[2].camera.T_camera_design == POSE and got[2].truth == made[2].truth


def test_record_count_limits_the_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for k, frame in enumerate(frames(3)):
        write_frame_dir(frame, tmp_path / "frames" / f"f{k}")
    out = tmp_path / "two.db3"
    assert main(["record", "--out", str(out), "--frames", str(tmp_path / "frames"), "--count", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 2


def test_record_from_an_empty_folder_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    code = main(["record", "--out", str(tmp_path / "x.db3"), "--frames", str(tmp_path / "empty")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and str(tmp_path / "empty") in err
    assert not (tmp_path / "x.db3").exists()


def test_record_refuses_an_output_that_is_not_db3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_frame_dir(frames(1)[0], tmp_path / "f0")
    assert main(["record", "--out", str(tmp_path / "x.bag"), "--frames", str(tmp_path / "f0")]) == 2
    assert ".db3" in capsys.readouterr().err


def test_record_from_a_simulated_site_records_a_growing_build(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from appliance.design.model import save_design

    save_design(provisional_design(), tmp_path / "components.json")
    site = tmp_path / "site.yaml"
    site.write_text("design: components.json\ncamera:\n  type: sim\n  seed: 1\n")
    out = tmp_path / "sim.db3"
    assert main(["record", "--out", str(out), "--config", str(site), "--count", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 2
    with open_camera(RecordingCamera(path=out)) as cam:
        first, last = cam.read(), cam.read()
    assert first.truth is not None and last.truth is not None
    assert 0 < len(first.truth["installed"]) < len(last.truth["installed"]) == 27


def test_recorded_build_order_puts_every_member_after_its_prerequisites() -> None:
    from appliance.camera.commands import build_order

    design = provisional_design()
    order = build_order(design)
    assert sorted(order) == sorted(design.ids())
    position = {cid: k for k, cid in enumerate(order)}
    for comp in design.components:
        assert all(position[p] < position[comp.component_id] for p in comp.prerequisites)
