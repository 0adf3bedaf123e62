"""Members as a crew places them: misplaced boards found, correctly placed ones never flagged.

Frames come from the renderer with crew placement error on every member (up to 0.5 in and
a degree or two, lumber +-2 % wide, bowed studs) and two installed members per frame
misplaced (``appliance.sim.render.placement.misplacement``: 2-4 in, 5-10 deg, or both).
camera.json carries the nominal pose; every frame is calibrated from its own markers
first (a refused frame is counted and skipped). Then perception and the geometric agents
with reconciliation decide every member. Seeds from 7000 on were never tuned on.

    python -m tests.bench.bench_placement [--frames N] [--seed K]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from appliance.sim.render.placement import misplacement
from appliance.sim.scene import PlacementSpec, random_scene

MIN_VISIBLE = 0.5


def _moved(comp, m) -> np.ndarray:  # noqa: ANN001
    """A member's footprint as the override lays it (turned about its centre, shifted)."""
    corners = np.asarray(comp.geometry.corners, float)
    c = corners.mean(axis=0)
    t = math.radians(m.angle_deg)
    R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    return c + (corners - c) @ R.T + np.asarray(m.offset_in)


def _physical(design, cid: str, m, installed: set[str], moved_boards: list) -> bool:  # noqa: ANN001
    """A crew can lay the board so: on the table, not on another board's footprint, not
    through another misplaced board, and not a lower layer hidden under its upper layer (a
    board lying in another member's empty slot is that member; a stud between plates
    cannot slide along its length)."""
    import cv2

    by = design.by_id()
    comp = by[cid]
    moved = _moved(comp, m).astype(np.float32)
    x0, y0, x1, y1 = design.extent()
    if moved[:, 0].min() < x0 - 2 or moved[:, 0].max() > x1 + 2 or moved[:, 1].min() < y0 - 2 \
            or moved[:, 1].max() > y1 + 2:
        return False
    area = comp.geometry.length * comp.geometry.width
    for other in moved_boards:  # two boards cannot lie in one place
        inter, _ = cv2.intersectConvexConvex(moved, other)
        if inter > min(1.5, 0.1 * area):
            return False
    for o in design.components:
        if o.component_id == cid:
            continue
        same = o.geometry.bounding_box == comp.geometry.bounding_box
        if same and o.component_id in installed and o.geometry.z_range[0] >= comp.geometry.z_range[1]:
            return False  # under an installed upper layer
        if same:
            continue
        inter, _ = cv2.intersectConvexConvex(moved, np.asarray(o.geometry.corners, np.float32))
        if inter > min(1.5, 0.1 * area):  # more than a corner on another board's footprint
            return False
    return True


def _scene(seed: int, kind: str, design, installed: list[str], rng: np.random.Generator):  # noqa: ANN001, ANN202
    setting = "outdoor" if kind == "outdoor" else "indoor"
    clutter = kind == "cluttered"
    scene = random_scene(seed, setting, clutter=clutter, people=int(clutter and rng.random() < 0.5))
    overrides: dict = {}
    for cid in rng.permutation(installed):
        for _ in range(20):
            m = misplacement(rng)
            boards = [_moved(design.by_id()[k], o).astype(np.float32) for k, o in overrides.items()]
            if _physical(design, str(cid), m, set(installed), boards):
                overrides[str(cid)] = m
                break
        if len(overrides) == 2:
            break
    return scene.model_copy(update={"reported_pose": "nominal", "placement": PlacementSpec(
        crew=True, overrides=overrides)})


def bench_frame(design, workcell, seed: int, kind: str):  # noqa: ANN001, ANN201
    """The bench's frame of this seed, its pose calibrated from its own markers (None when
    calibration refuses it)."""
    from appliance.perception.calibration import CalibrationError, calibrate
    from appliance.sim.render.frame import render_frame

    ids = design.ids()
    rng = np.random.default_rng([seed, 11])
    installed = sorted(ids) if rng.random() < 0.5 else sorted(
        rng.choice(ids, size=int(rng.integers(8, len(ids))), replace=False).tolist())
    scene = _scene(seed, kind, design, installed, rng)
    frame = render_frame(design, installed, scene, workcell)
    try:
        cal = calibrate(frame, workcell)
    except CalibrationError:
        return None
    frame.camera.T_camera_design = cal.T_camera_design.tolist()
    return frame


def main(argv: list[str] | None = None) -> None:
    """The figures on ``--frames`` frames from ``--seed`` on."""
    import cv2

    from appliance.agents.base import AgentChain
    from appliance.agents.geometric import GeometricBackend
    from appliance.design.importer import import_design
    from appliance.perception.pipeline import perceive
    from appliance.state.synthesis import synthesize
    from appliance.workcell import load_workcell

    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=7000)
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    design = import_design("configs/designs/reference-frame.dxf")
    workcell = load_workcell()
    chain = AgentChain([GeometricBackend()])
    ids = design.ids()
    found = want = false_flags = placed_seen = wrong = scored = refused = 0
    missed: list[str] = []
    flagged: list[str] = []
    errors: list[str] = []
    off_err: list[float] = []
    reg_ms: list[float] = []
    kinds = ("clean", "cluttered", "outdoor")
    for k in range(args.frames):
        seed = args.seed + k
        frame = bench_frame(design, workcell, seed, kinds[k % 3])
        if frame is None:
            refused += 1
            continue
        truth = frame.truth
        perceive(frame, design)  # the pose's sampling maps (a fixed camera builds them once)
        t0 = time.perf_counter()
        p = perceive(frame, design)
        reg_ms.append(p.timings_ms.get("registration", 0.0))
        del t0
        state = synthesize(design, frame, p, chain)
        by = {c.component_id: c for c in state.components}
        bad = set(truth.get("misplaced", []))
        visible = truth.get("visible", {})
        placement = truth.get("placement", {})
        for cid in ids:
            c = by[cid]
            right = (cid in truth["installed"] and cid not in bad) == (c.status == "installed")
            scored += 1
            wrong += int(not right)
            if not right:
                errors.append(f"{seed}:{cid}:{c.status}:{c.match_status}:{c.reason[:90]}")
            if visible.get(cid, 0.0) < MIN_VISIBLE:
                continue
            if cid in bad:
                want += 1
                if c.match_status == "misplaced":
                    found += 1
                else:
                    missed.append(f"{seed}:{cid}:{c.match_status}:{placement[cid]['offset_in']}"
                                  f"/{placement[cid]['angle_deg']:.1f}")
            elif cid in truth["installed"]:
                placed_seen += 1
                if c.match_status == "misplaced":
                    false_flags += 1
                    flagged.append(f"{seed}:{cid}:{c.reason[:80]}")
                ev = next(e for e in p.evidence if e.component_id == cid)
                got = getattr(ev, "offset_in", None)
                if got is not None and getattr(ev, "placement", "") == "on_footprint":
                    true = placement[cid]["offset_in"]
                    off_err.append(math.hypot(got[0] - true[0], got[1] - true[1]))
    print(f"misplaced_detected: {100 * found / max(want, 1):.1f} % (target >= 95; {found}/{want} "
          f"visible misplaced members)")
    print(f"misplaced_false: {false_flags} of {placed_seen} correctly placed visible members "
          f"(target 0)")
    print(f"placement_component_accuracy: {100 * (1 - wrong / max(scored, 1)):.2f} % "
          f"(misplaced counted as not installed; {wrong} wrong of {scored})")
    print(f"placement_offset_error_p50: {statistics.median(off_err):.2f} in "
          f"(measured vs true centre shift, correctly placed members)")
    print(f"registration_time_p50: {statistics.median(reg_ms):.1f} ms/frame")
    print(f"calibration_refused: {refused} of {args.frames} frames (skipped)")
    for line in missed[:10]:
        print(f"  missed {line}")
    for line in flagged[:10]:
        print(f"  flagged {line}")
    for line in errors[:12]:
        print(f"  wrong {line}")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
