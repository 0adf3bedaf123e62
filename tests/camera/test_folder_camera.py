"""The folder camera, the Camera contract and the typed errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from appliance.camera.base import is_new_frame
from appliance.camera.errors import (
    CameraError,
    CameraTimeoutError,
    CameraUnavailableError,
    CorruptRecordingError,
    EndOfStreamError,
)
from appliance.camera.folder import FolderFrameCamera
from appliance.camera.frame import write_frame_dir
from appliance.camera.registry import open_camera
from appliance.camera.settings import FolderCamera, SimCamera
from appliance.errors import BadInputError
from tests.camera.helpers import frames


def _folder(tmp_path: Path, count: int = 3) -> tuple[Path, list]:
    made = frames(count)
    for k, frame in enumerate(made):
        write_frame_dir(frame, tmp_path / f"frame_{k:03d}")
    return tmp_path, made


def test_corrupt_recording_error_is_bad_input_and_a_camera_error() -> None:
    exc = CorruptRecordingError("/data/a.db3", "file is\nnot a database")
    assert isinstance(exc, BadInputError) and isinstance(exc, CameraError)
    assert exc.one_line() == "/data/a.db3: file is not a database" == str(exc)


def test_camera_timeout_is_a_stdlib_timeout() -> None:
    assert isinstance(CameraTimeoutError("no frame"), TimeoutError)


def test_folder_camera_reads_frames_in_name_order_then_ends(tmp_path: Path) -> None:
    root, made = _folder(tmp_path)
    with open_camera(FolderCamera(path=root)) as cam:
        got = [cam.read() for _ in made]
        assert cam.health().ok and cam.health().frames_read == 3
        with pytest.raises(EndOfStreamError):
            cam.read()
        assert cam.health().status == "down"
    assert cam.health().status != "ok"
    for want, have in zip(made, got, strict=True):
        assert np.array_equal(want.color, have.color) and np.array_equal(want.depth, have.depth)
        assert have.truth == want.truth and have.camera.T_camera_design == want.camera.T_camera_design
    assert [f.index for f in got] == [0, 1, 2]


def test_looping_folder_keeps_frame_numbers_increasing(tmp_path: Path) -> None:
    root, _ = _folder(tmp_path, 2)
    cam = FolderFrameCamera(FolderCamera(path=root, loop=True))
    got = [cam.read() for _ in range(5)]
    assert [f.index for f in got] == [0, 1, 2, 3, 4]
    assert np.array_equal(got[0].color, got[2].color)  # same picture, yet a new frame
    assert all(is_new_frame(a, b) for a, b in zip(got, got[1:], strict=False))
    cam.close()


def test_empty_folder_is_unavailable_and_health_says_why(tmp_path: Path) -> None:
    cam = FolderFrameCamera(FolderCamera(path=tmp_path))
    assert cam.health().status == "closed"
    with pytest.raises(CameraUnavailableError, match="no frame folders"):
        cam.open()
    assert cam.health().status == "down" and "no frame folders" in cam.health().reason


def test_corrupt_frame_in_folder_names_the_file(tmp_path: Path) -> None:
    root, _ = _folder(tmp_path, 2)
    (root / "frame_001" / "color.png").write_bytes(b"not a png")
    cam = FolderFrameCamera(FolderCamera(path=root))
    cam.read()
    with pytest.raises(CorruptRecordingError) as info:
        cam.read()
    assert info.value.source == str(root / "frame_001" / "color.png")


def test_construction_does_no_io(tmp_path: Path) -> None:
    cam = open_camera(FolderCamera(path=tmp_path / "not-there"))
    assert cam.health().status == "closed"
    with pytest.raises(CameraUnavailableError):
        cam.read()


def test_sim_camera_without_a_design_is_unavailable() -> None:
    with pytest.raises(CameraUnavailableError, match="needs a design"):
        open_camera(SimCamera()).open()


def test_core_camera_modules_never_import_the_realsense_sdk() -> None:
    import subprocess
    import sys

    code = (
        "import sys, appliance.camera, appliance.camera.registry, appliance.camera.commands, "
        "appliance.camera.folder, appliance.camera.sim, appliance.camera.recording; "
        "sys.exit('pyrealsense2' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
