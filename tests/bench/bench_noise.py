"""Depth noise sensitivity: member accuracy (M+F, geometric agents) at three stereo
subpixel errors, 0.05, 0.08 (the D435/D455 figure commonly quoted, the simulator's default)
and 0.10 px.

The same scenes at each level (indoor and outdoor alternating, crew placement error with
slips, the nominal pose in camera.json, every frame calibrated from its own markers; a
refused frame is counted, never scored with the true pose). Occluded verdicts are left out
of the accuracy and counted. Simulator figures: an upper bound of what a site gets.

    python -m tests.bench.bench_noise [--frames N] [--seed K]
"""

from __future__ import annotations

import argparse

import numpy as np

LEVELS = (0.05, 0.08, 0.10)


def main(argv: list[str] | None = None) -> None:
    """One row per noise level and setting."""
    import cv2

    from appliance.agents.base import AgentChain
    from appliance.agents.geometric import GeometricBackend
    from appliance.design.importer import import_design
    from appliance.perception.calibration import CalibrationError, calibrate
    from appliance.perception.pipeline import perceive
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import PlacementSpec, random_scene
    from appliance.state.evaluate import Cell, truth_installed
    from appliance.state.synthesis import synthesize
    from appliance.workcell import load_workcell

    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=8, help="frames per level")
    ap.add_argument("--seed", type=int, default=8100)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    design = import_design("configs/designs/reference-frame.dxf")
    workcell = load_workcell()
    chain = AgentChain([GeometricBackend()])
    ids = design.ids()
    for level in LEVELS:
        cells = {"indoor": Cell(), "outdoor": Cell()}
        refused = 0
        for k in range(args.frames):
            seed = args.seed + k
            setting = ("indoor", "outdoor")[k % 2]
            rng = np.random.default_rng([seed, 3])
            installed = sorted(ids) if rng.random() < 0.4 else sorted(
                rng.choice(ids, size=int(rng.integers(6, len(ids))), replace=False).tolist())
            scene = random_scene(seed, setting).model_copy(update={
                "reported_pose": "nominal", "depth_subpixel_px": level,
                "placement": PlacementSpec(crew=True)})
            frame = render_frame(design, installed, scene, workcell)
            try:
                frame.camera.T_camera_design = calibrate(frame, workcell).T_camera_design.tolist()
            except CalibrationError:
                refused += 1
                continue
            state = synthesize(design, frame, perceive(frame, design), chain)
            cells[setting].add(truth_installed(frame.truth), set(state.installed), ids, str(seed),
                               set(state.occluded()), frame.truth.get("visible"))
        for setting, cell in cells.items():
            d = cell.as_dict()
            acc = "-" if d["accuracy"] is None else f"{100 * d['accuracy']:.2f} %"
            print(f"noise_{level:.2f}px_{setting}: {acc} member accuracy M+F ({cell.frames} "
                  f"frames, {d['false_installed']} false installed, {d['false_uninstalled']} "
                  f"false uninstalled, {d['occluded']} occluded; {refused} refused in all)")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
