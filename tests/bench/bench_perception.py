"""Perception figures on synthetic workcell frames: recall/precision, calibration, time.

The frames come from the real renderer (appliance.sim.dataset.make_dataset), rendered once
into a cache folder (``FRAMEWRIGHT_PERCEPTION_BENCH_DIR``, default a folder in the system
temp dir) and reused. Each frame is calibrated from its markers first; perception then runs
on the calibrated pose. Scoring: appliance.perception.scoring (one-to-one matches of
rectangles to the visible footprints of installed members). Times are CPU time
(time.process_time) and wall time with cv2 on one thread; run pinned (taskset -c 1).

A frame whose markers do not calibrate is never scored with the simulator's true pose: the
box's own pose check (appliance.perception.pose.PoseSolver) decides camera.json's pose, and
those frames are reported on their own lines (scored with the checked pose, or refused).
"""

from __future__ import annotations

import hashlib
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

INDOOR, OUTDOOR, SEED = 16, 8, 5
NAMES = ("indoor_clean", "indoor_cluttered", "outdoor_clean")


def _design():
    from appliance.design.importer import import_design

    return import_design("configs/designs/reference-frame.dxf")


def _simulator_version() -> str:
    """A digest of the renderer's source: a dataset cached by other code is not reused."""
    import appliance.sim

    root = Path(appliance.sim.__file__).parent
    digest = hashlib.sha1()
    for path in sorted([*root.glob("render/*.py"), *(root / f for f in (
            "dataset.py", "scene.py", "buildorder.py"))]):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:10]


def dataset_dir(design, indoor: int = INDOOR, outdoor: int = OUTDOOR,  # noqa: ANN001
                seed: int = SEED) -> Path:
    """The cached bench dataset (rendered on first use, reused while the simulator is unchanged)."""
    from appliance.sim.dataset import make_dataset

    root = Path(os.environ.get("FRAMEWRIGHT_PERCEPTION_BENCH_DIR")
                or Path(tempfile.gettempdir()) / "framewright-perception-bench")
    name = f"{design.frame_id}-{indoor}-{outdoor}-{seed}-site-{_simulator_version()}"
    out = root / name.replace(" ", "_")
    if not (out / "dataset.json").exists():  # make_dataset writes it last: a complete set
        make_dataset(design, out, indoor=indoor, outdoor=outdoor, seed=seed)
    return out


def _table_error_in(T_est, T_true, K, design) -> float:  # noqa: ANN001
    from appliance.perception.geometry import INCH, project, rays_to_plane

    x0, y0, x1, y1 = (v * INCH for v in design.extent())
    pts = np.array([[x, y, 0.0] for x in np.linspace(x0, x1, 7) for y in np.linspace(y0, y1, 4)])
    px = project(pts, K, T_true)
    moved = rays_to_plane(px, K, T_est, 0.0)[:, :2]
    return float(np.sqrt(np.mean(np.sum((moved - pts[:, :2]) ** 2, axis=1)))) / INCH


def _timed(fn, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
    c, w = time.process_time(), time.perf_counter()
    out = fn(*args, **kwargs)
    return out, (time.process_time() - c) * 1000, (time.perf_counter() - w) * 1000


def main(argv: list[str] | None = None) -> None:
    """The figures on the bench set (or, with --seed/--indoor/--outdoor, another set)."""
    import argparse

    import cv2

    from appliance.camera.frame import read_frame_dir
    from appliance.perception.calibration import CalibrationError, calibrate
    from appliance.perception.pipeline import perceive
    from appliance.perception.pose import PoseRefusedError, PoseSolver
    from appliance.perception.scoring import Score, score_frame
    from appliance.perception.settings import PerceptionSettings
    from appliance.perception.tracking import Tracker
    from appliance.workcell import load_workcell

    ap = argparse.ArgumentParser(prog="bench_perception")
    ap.add_argument("--seed", type=int, default=SEED, help="dataset seed (a held-out set)")
    ap.add_argument("--indoor", type=int, default=INDOOR, help="indoor frames (half cluttered)")
    ap.add_argument("--outdoor", type=int, default=OUTDOOR, help="outdoor frames")
    args = ap.parse_args([] if argv is None else argv)
    cv2.setNumThreads(1)
    design = _design()
    workcell = load_workcell()
    folder = dataset_dir(design, args.indoor, args.outdoor, args.seed)
    scores: dict[str, Score] = {}
    cal_err, fast_cpu, fast_wall, paper_cpu, paper_wall, profiles = [], [], [], [], [], []
    paper_scores: dict[str, Score] = {}
    refused: list[str] = []
    checked: list[str] = []  # no calibration: camera.json's pose, checked against the depth
    refused_right: list[str] = []  # refused although camera.json's pose was right
    checked_score = Score()
    solver = PoseSolver(workcell, design=design)
    unsure: list[bool] = []
    trackers: dict[str, Tracker] = {}
    paper_trackers: dict[str, Tracker] = {}
    cal_ms: list[float] = []
    try:  # warm up (imports, the ArUco detector): the timed calibrations start from scratch
        calibrate(read_frame_dir(next(p for p in sorted(folder.iterdir()) if p.is_dir())), workcell)
    except CalibrationError:
        pass
    for fd in sorted(p for p in folder.iterdir() if p.is_dir()):
        frame = read_frame_dir(fd)
        truth = frame.truth or json.loads((fd / "truth.json").read_text())
        name = f"{truth['setting']}_{'cluttered' if truth['clutter'] else 'clean'}"
        T_true = np.asarray(truth["T_camera_design"], float)  # camera.json: nominal or stale
        try:
            cal, c_ms, _ = _timed(calibrate, frame, workcell)
            cal_ms.append(c_ms)
        except CalibrationError:  # markers hidden (crew, clutter): the box checks camera.json
            try:
                decision = solver.solve(frame, fd / "camera.json")
            except PoseRefusedError:
                refused.append(fd.name)
                if _table_error_in(frame.camera.T(), T_true, frame.camera.K(), design) < 0.5:
                    refused_right.append(fd.name)
                continue
            checked.append(fd.name)
            frame.camera.T_camera_design = decision.T.tolist()
            p = perceive(frame, design, tracker=Tracker())
            checked_score = checked_score + score_frame(design, p, truth)[0]
            continue
        cal_err.append(_table_error_in(cal.T_camera_design, T_true, frame.camera.K(), design))
        frame.camera.T_camera_design = cal.T_camera_design.tolist()
        tracker = trackers.setdefault(name, Tracker())
        perceive(frame, design)  # builds the pose's sampling maps (fixed camera: done once)
        p, c_ms, w_ms = _timed(perceive, frame, design, tracker=tracker)
        fast_cpu.append(c_ms)
        fast_wall.append(w_ms)
        profiles.append(p.profile == truth["setting"])
        unsure.append(not (p.model_dump().get("profile_auto") or {}).get("sure", True))
        scores[name] = scores.get(name, Score()) + score_frame(design, p, truth)[0]
        slow = PerceptionSettings(fast=False)  # the paper's pipeline on the same frame
        pp, c_ms, w_ms = _timed(perceive, frame, design, slow, tracker=paper_trackers.setdefault(
            name, Tracker()), profile=p.profile)
        paper_cpu.append(c_ms)
        paper_wall.append(w_ms)
        paper_scores[name] = paper_scores.get(name, Score()) + score_frame(design, pp, truth)[0]
    for name in NAMES:
        s = scores.get(name, Score())
        print(f"perception_recall_{name}: {100 * s.recall:.1f} % (target >= 98)")
        print(f"perception_precision_{name}: {100 * s.precision:.1f} % (target >= 95)")
    for name in NAMES:
        s = paper_scores.get(name, Score())
        target = " (target >= 90)" if name == "indoor_clean" else " (baseline)"
        print(f"perception_paper_recall_{name}: {100 * s.recall:.1f} %{target}")
        print(f"perception_paper_precision_{name}: {100 * s.precision:.1f} % (baseline)")
    total = sum(scores.values(), Score())
    print(f"perception_recall_all: {100 * total.recall:.1f} % (target >= 98; {total.hit}/{total.want})")
    print(f"perception_precision_all: {100 * total.precision:.1f} % (target >= 95; {total.good}/{total.total})")
    paper = sum(paper_scores.values(), Score())
    print(f"perception_paper_recall_all: {100 * paper.recall:.1f} % (baseline; {paper.hit}/{paper.want})")
    print(f"perception_paper_precision_all: {100 * paper.precision:.1f} % (baseline; "
          f"{paper.good}/{paper.total})")
    print(f"calibration_error_p50: {statistics.median(cal_err):.3f} in (target < 0.25)")
    print(f"calibration_error_max: {max(cal_err):.3f} in (target < 0.25)")
    frames = len(profiles) + len(checked) + len(refused)
    print(f"frames_calibrated: {len(profiles)} of {frames} (scored above)")
    scored = (f"recall {100 * checked_score.recall:.1f} %, precision "
              f"{100 * checked_score.precision:.1f} %" if checked else "none scored")
    print(f"frames_pose_checked: {len(checked)} of {frames} (markers hidden; camera.json's pose "
          f"checked against the depth; {scored}, not in the figures above)")
    print(f"frames_pose_refused: {len(refused)} of {frames} (not scored; {len(refused_right)} "
          f"of them had a correct pose in camera.json, target 0)")
    print(f"calibration_time_p50: {statistics.median(cal_ms):.0f} ms cpu (target < 300, from scratch)")
    print(f"calibration_time_max: {max(cal_ms):.0f} ms cpu (target < 300)")
    print(f"auto_profile_correct: {100 * sum(profiles) / len(profiles):.0f} % (target 100; "
          f"{sum(profiles)}/{len(profiles)}, held-out fit figure: tests/bench/fit_profile.py)")
    print(f"auto_profile_unsure: {100 * sum(unsure) / len(unsure):.0f} % (safer profile used)")
    print(f"perception_time_fast_p50: {statistics.median(fast_cpu):.0f} ms/frame cpu (target < 150)")
    print(f"perception_time_fast_wall_p50: {statistics.median(fast_wall):.0f} ms/frame wall")
    print(f"perception_time_paper_p50: {statistics.median(paper_cpu):.0f} ms/frame cpu (baseline)")
    print(f"perception_time_paper_wall_p50: {statistics.median(paper_wall):.0f} ms/frame wall")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
