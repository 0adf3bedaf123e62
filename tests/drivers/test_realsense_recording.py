"""Synthetic frames -> .db3 (software_device + recorder) -> playback, on real librealsense."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyrealsense2")

from appliance.camera.errors import (  # noqa: E402
    CameraUnavailableError,
    CorruptRecordingError,
    EndOfStreamError,
)
from appliance.camera.recording import read_sidecar, sidecar_path  # noqa: E402
from appliance.camera.registry import open_camera  # noqa: E402
from appliance.camera.settings import RecordingCamera  # noqa: E402
from appliance.errors import BadInputError  # noqa: E402
from drivers.realsense.recorder import record_frames  # noqa: E402
from tests.camera.helpers import POSE, frames  # noqa: E402


def _play_all(path: Path, **settings: object) -> list:
    cam = open_camera(RecordingCamera(path=path, **settings))  # type: ignore[arg-type]
    got = []
    with cam:
        while True:
            try:
                got.append(cam.read(timeout_s=2.0))
            except EndOfStreamError:
                break
    return got


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    made = frames(6)
    path = tmp_path_factory.mktemp("rec") / "build.db3"
    summary = record_frames(made, path, fps=30, source="test")
    assert summary.frames == 6 and path.stat().st_size > 6 * 320 * 240 * 5
    return path, made


def test_round_trip_returns_the_same_frames_bit_exact(recorded: tuple[Path, list]) -> None:
    path, made = recorded
    got = _play_all(path)
    assert len(got) == len(made)
    for want, have in zip(made, got, strict=True):
        assert have.index == want.index
        assert np.array_equal(have.color, want.color)
        assert np.array_equal(have.depth, want.depth)
        assert have.camera.model_dump() == want.camera.model_dump()
        assert have.truth == want.truth
        assert have.meta["aligned"] is False  # already registered: rs.align would resample it
    stamps = [f.timestamp for f in got]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)


def test_full_size_recording_round_trip(tmp_path: Path) -> None:
    made = frames(3, 1280, 720, seed=3)
    path = tmp_path / "hd.db3"
    record_frames(made, path)
    got = _play_all(path)
    assert [f.index for f in got] == [0, 1, 2]
    assert all(np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)
               for a, b in zip(made, got, strict=True))
    assert (got[0].camera.width, got[0].camera.height) == (1280, 720)


def test_sidecar_keeps_the_camera_pose(recorded: tuple[Path, list]) -> None:
    path, _ = recorded
    sidecar = read_sidecar(path)
    assert sidecar is not None and sidecar.T_camera_design == POSE
    assert [f.frame_number for f in sidecar.frames] == list(range(6))


def test_without_sidecar_the_pose_comes_from_camera_json(recorded: tuple[Path, list], tmp_path: Path) -> None:
    path, _ = recorded
    copy = tmp_path / "copy.db3"
    copy.write_bytes(path.read_bytes())
    pose = [[1, 0, 0, 0.5], [0, -1, 0, 0.5], [0, 0, -1, 4.0], [0, 0, 0, 1]]
    camera_json = tmp_path / "camera.json"
    camera_json.write_text(json.dumps({"T_camera_design": pose}))
    got = _play_all(copy, camera_json=camera_json)
    assert len(got) == 6 and got[0].camera.T_camera_design == pose and got[0].truth is None


def test_looping_recording_starts_again(recorded: tuple[Path, list]) -> None:
    path, made = recorded
    with open_camera(RecordingCamera(path=path, loop=True)) as cam:
        got = [cam.read(timeout_s=2.0) for _ in range(len(made) + 2)]
    assert [f.index for f in got] == [0, 1, 2, 3, 4, 5, 0, 1]
    assert np.array_equal(got[6].depth, made[0].depth)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_corrupt_recording_is_a_one_line_bad_input(recorded: tuple[Path, list], tmp_path: Path, damage: str) -> None:
    path, _ = recorded
    bad = tmp_path / f"{damage}.db3"
    data = path.read_bytes()
    bad.write_bytes({"truncated": data[: len(data) // 3], "garbage": bytes(range(256)) * 40,
                     "empty": b""}[damage])
    cam = open_camera(RecordingCamera(path=bad))
    with pytest.raises(CorruptRecordingError) as info:
        cam.open()
    assert isinstance(info.value, BadInputError)
    assert info.value.source == str(bad) and "\n" not in info.value.one_line()
    assert cam.health().status == "down"


def test_corrupt_sidecar_names_the_sidecar(recorded: tuple[Path, list], tmp_path: Path) -> None:
    path, _ = recorded
    copy = tmp_path / "c.db3"
    copy.write_bytes(path.read_bytes())
    sidecar_path(copy).write_text("{not json")
    with pytest.raises(CorruptRecordingError) as info:
        open_camera(RecordingCamera(path=copy)).open()
    assert info.value.source == str(sidecar_path(copy))


def test_missing_recording_is_unavailable(tmp_path: Path) -> None:
    with pytest.raises(CameraUnavailableError, match="does not exist"):
        open_camera(RecordingCamera(path=tmp_path / "none.db3")).open()


def test_recorder_refuses_frames_of_another_size(tmp_path: Path) -> None:
    mixed = frames(1) + frames(1, 160, 120)
    with pytest.raises(BadInputError, match="intrinsics differ|is 160x120"):
        record_frames(mixed, tmp_path / "mixed.db3")
