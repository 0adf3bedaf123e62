"""Perception figures on synthetic workcell frames: recall/precision, calibration, time."""

from __future__ import annotations

import statistics
import time

import numpy as np

from appliance.perception.calibration import calibrate
from appliance.perception.geometry import INCH, project, rays_to_plane
from appliance.perception.pipeline import perceive
from appliance.perception.refinement import intersection, polygon_area
from appliance.perception.settings import PerceptionSettings
from appliance.perception.tracking import Tracker

SETTINGS = [("indoor_clean", "indoor", False, 0), ("indoor_cluttered", "indoor", True, 2),
            ("outdoor", "outdoor", False, 1)]
FRAMES_PER_SETTING = 3


def _design():
    try:
        from appliance.design.importer import import_design

        return import_design("configs/designs/reference-frame.dxf")
    except Exception:  # noqa: BLE001 - the bench falls back to the answer key, and says so
        from tests.fixtures.reference_frame import provisional_design

        print("note: design importer unavailable, using the reference answer key")
        return provisional_design()


def _scores(design, perception, truth):
    installed = set(truth["installed"])
    visible = truth.get("visible", {})
    polys = {c.component_id: np.array(c.geometry.corners) for c in design.components}
    rects = [np.array(r.corners) for r in perception.rectangles]
    want = [cid for cid in installed if visible.get(cid, 1.0) >= 0.5]
    hit = 0
    for cid in want:
        poly = polys[cid]
        need = 0.4 * visible.get(cid, 1.0) * polygon_area(poly)
        if any((i := intersection(r, poly)[0]) >= 0.5 * polygon_area(r) and i >= need
               for r in rects):
            hit += 1
    good = 0
    for r in rects:
        share = max((intersection(r, polys[c])[0] for c in installed), default=0.0)
        good += share >= 0.5 * polygon_area(r)
    return hit, len(want), good, len(rects)


def _table_error_in(T_est, T_true, K, design):
    x0, y0, x1, y1 = (v * INCH for v in design.extent())
    pts = np.array([[x, y, 0.0] for x in np.linspace(x0, x1, 7) for y in np.linspace(y0, y1, 4)])
    px = project(pts, K, T_true)
    moved = rays_to_plane(px, K, T_est, 0.0)[:, :2]
    return float(np.sqrt(np.mean(np.sum((moved - pts[:, :2]) ** 2, axis=1)))) / INCH


def main() -> None:
    from appliance.sim.render import render_frame
    from appliance.sim.scene import random_scene
    from appliance.workcell import load_workcell

    design = _design()
    workcell = load_workcell()
    ids = design.ids()
    rng = np.random.default_rng(0)
    cal_err, fast_ms, paper_ms, profiles = [], [], [], []
    for name, setting, clutter, people in SETTINGS:
        hit = want = good = total = 0
        tracker = Tracker()
        for k in range(FRAMES_PER_SETTING):
            installed = [c for c in ids if rng.random() > 0.2]
            scene = random_scene(100 + 10 * k + len(name), setting, clutter, people)
            frame = render_frame(design, installed, scene, workcell)
            cal = calibrate(frame, workcell)
            cal_err.append(_table_error_in(cal.T_camera_design, frame.camera.T(),
                                           frame.camera.K(), design))
            frame.camera.T_camera_design = cal.T_camera_design.tolist()
            p = perceive(frame, design, tracker=Tracker())  # fresh: no help from the past
            profiles.append(p.profile == setting)
            h, w, g, t = _scores(design, p, frame.truth)
            hit, want, good, total = hit + h, want + w, good + g, total + t
            t0 = time.perf_counter()
            perceive(frame, design, tracker=tracker, profile=setting)  # warm: reused clusters
            fast_ms.append((time.perf_counter() - t0) * 1000)
            if k == 0:
                t0 = time.perf_counter()
                perceive(frame, design, PerceptionSettings(fast=False), profile=setting)
                paper_ms.append((time.perf_counter() - t0) * 1000)
        print(f"perception_recall_{name}: {100 * hit / max(want, 1):.1f} % (target >= 98)")
        print(f"perception_precision_{name}: {100 * good / max(total, 1):.1f} % (target >= 95)")
    print(f"calibration_error_p50: {statistics.median(cal_err):.3f} in (target < 0.25)")
    print(f"calibration_error_max: {max(cal_err):.3f} in (target < 0.25)")
    print(f"auto_profile_correct: {100 * sum(profiles) / len(profiles):.0f} % (target 100)")
    print(f"perception_time_fast_p50: {statistics.median(fast_ms):.0f} ms/frame (target < 150)")
    print(f"perception_time_paper_p50: {statistics.median(paper_ms):.0f} ms/frame (baseline)")


if __name__ == "__main__":
    main()
