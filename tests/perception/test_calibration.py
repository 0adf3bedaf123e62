import json

import numpy as np
import pytest

from appliance.camera.frame import write_frame_dir
from appliance.cli import main
from appliance.perception.calibration import CalibrationError, calibrate, markers_moved
from appliance.perception.geometry import INCH, project, rays_to_plane
from tests.perception.synth import LAYOUT, camera_pose, render


def _table_error_in(T_est, T_true, K):
    pts = np.array([[x, y, 0.0] for x in np.linspace(0, 6.1, 6) for y in np.linspace(0, 2.5, 4)])
    px = project(pts, K, T_true)
    return float(np.sqrt(np.mean(np.sum((rays_to_plane(px, K, T_est, 0)[:, :2] - pts[:, :2]) ** 2,
                                        axis=1)))) / INCH


def test_markers_give_the_true_pose_within_a_quarter_inch(frame):
    cal = calibrate(frame, LAYOUT)
    assert cal.marker_ids == [0, 1, 2, 3, 4, 5]
    assert cal.error_px < 1.5
    assert _table_error_in(cal.T_camera_design, frame.camera.T(), frame.camera.K()) < 0.25
    assert cal.error_in < 0.25


def test_calibration_refuses_too_few_markers(design):
    one = dict(LAYOUT, markers=LAYOUT["markers"][:1])
    f = render(design, set(), layout=one, seed=3)
    with pytest.raises(CalibrationError, match="found 1 of the workcell's 6 markers"):
        calibrate(f, LAYOUT)


def test_two_markers_with_the_table_depth_calibrate_with_an_honest_bound(design):
    two = dict(LAYOUT, markers=[LAYOUT["markers"][0], LAYOUT["markers"][3]])
    f = render(design, set(), T=camera_pose(3.75, tilt_deg=4, yaw_deg=-2), layout=two, seed=3)
    cal = calibrate(f, LAYOUT)
    assert cal.marker_ids == [0, 3]
    assert _table_error_in(cal.T_camera_design, f.camera.T(), f.camera.K()) <= cal.error_in < 0.25
    f.depth = np.zeros_like(f.depth)
    with pytest.raises(CalibrationError, match="too little table depth"):
        calibrate(f, LAYOUT)


def test_calibration_refuses_a_layout_that_disagrees_with_the_table(frame):
    moved = dict(LAYOUT, markers=[dict(m) for m in LAYOUT["markers"]])
    moved["markers"][2]["center"] = [6.0, -0.05]  # the file says 0.3 m from where it lies
    with pytest.raises(CalibrationError, match="reprojection error"):
        calibrate(frame, moved)


def test_markers_moved_detects_a_shifted_camera_but_not_a_still_one(design, frame):
    cal = calibrate(frame, LAYOUT)
    assert not markers_moved(frame, cal)
    shifted = render(design, set(), T=camera_pose(3.7, target=(3.10, 1.2336), tilt_deg=3,
                                                 yaw_deg=1.5), seed=4)
    assert markers_moved(shifted, cal)


def test_cli_calibrate_writes_camera_json_keeping_the_rest(tmp_path, frame, capsys):
    f = render(frame_design := __import__("tests.fixtures.reference_frame", fromlist=["x"])
               .provisional_design(), set(), T=camera_pose(3.75, tilt_deg=2), seed=5)
    del frame_design
    truth = f.camera.T()
    f.camera.T_camera_design = np.eye(4).tolist()
    write_frame_dir(f, tmp_path / "f")
    wc = tmp_path / "workcell.yaml"
    wc.write_text(json.dumps({k: LAYOUT[k] for k in ("aruco_dictionary", "marker_size_m",
                                                     "markers")}))
    assert main(["calibrate", "--frame", str(tmp_path / "f"), "--workcell", str(wc), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["written"] and out["error_in"] < 0.25
    cam = json.loads((tmp_path / "f" / "camera.json").read_text())
    assert cam["fx"] == 640.0 and cam["width"] == 1280
    assert np.abs(np.array(cam["T_camera_design"]) - truth).max() < 0.01


def test_cli_calibrate_bad_folder_exits_2(tmp_path, capsys):
    assert main(["calibrate", "--frame", str(tmp_path / "nope")]) == 2
    assert "not a frame folder" in capsys.readouterr().err


def _three_in_a_row(design, tilt_deg, seed):
    row = dict(LAYOUT, markers=[m for m in LAYOUT["markers"] if m["id"] in (3, 4, 5)])
    return render(design, set(), T=camera_pose(3.8, tilt_deg=tilt_deg, yaw_deg=2.0), layout=row,
                  seed=seed)


@pytest.mark.parametrize("tilt_deg", [3.0, 6.0])
def test_three_markers_in_a_row_are_pinned_by_the_table_depth(design, tilt_deg):
    f = _three_in_a_row(design, tilt_deg, seed=11)
    cal = calibrate(f, LAYOUT)
    true = _table_error_in(cal.T_camera_design, f.camera.T(), f.camera.K())
    assert cal.marker_ids == [3, 4, 5]
    assert true < 0.25
    assert cal.error_in >= true  # the reported bound does not understate the real error


def test_error_bound_is_not_below_the_true_error_over_varied_views(design, installed):
    for seed, (height, tilt, yaw) in enumerate([(3.6, 0.0, -3.0), (3.9, 6.5, 4.0), (4.0, 9.5, 1.0)]):
        f = render(design, installed, T=camera_pose(height, tilt_deg=tilt, yaw_deg=yaw),
                   seed=20 + seed, depth_noise_m=0.02)
        cal = calibrate(f, LAYOUT)
        assert cal.error_in >= _table_error_in(cal.T_camera_design, f.camera.T(), f.camera.K())


def test_three_markers_without_table_depth_are_refused(design):
    f = _three_in_a_row(design, 6.0, seed=12)
    f.depth = np.zeros_like(f.depth)
    with pytest.raises(CalibrationError, match="too little table depth"):
        calibrate(f, LAYOUT)


def test_depth_that_disagrees_with_the_markers_is_refused(frame):
    bent = __import__("copy").copy(frame)
    h, w = frame.depth.shape
    ramp = (np.arange(w)[None, :] - w / 2) * 0.15  # depth units (mm): a 0.7 deg false tilt
    bent.depth = np.clip(frame.depth + ramp, 0, 65535).astype(np.uint16)
    with pytest.raises(CalibrationError, match="markers and the table depth disagree"):
        calibrate(bent, LAYOUT)
