"""Members as a crew places them: the detection curve of the placement tolerance.

Frames come from the renderer with crew placement error on every member (a careful lay:
up to 0.6 in and 1.5 deg, lumber +-2 % wide, bowed studs) and, for a third of the board
groups, a slip drawn uniformly over the whole range (0-3 in, 0-10 deg, or both; never
through another member's footprint), so the tolerance is measured across the range and
not across a gap. The truth judges each board by the same rule as the product
(:mod:`appliance.design.tolerance`, default 1.0 in /
3.0 deg). camera.json carries the nominal pose; every frame is calibrated from its own
markers first (a refused frame is counted and skipped). Then perception and the geometric
agents with reconciliation decide every member. Seeds from 7000 on were never tuned on.

Printed: the detection curve (true centre offset bin -> share reported misplaced, boards
turned within the angle tolerance; and true turn bin -> share, boards shifted under half
the offset tolerance), the false-flag rate at the default tolerance (boards truly within
it reported misplaced, and those well within it, under 0.75 of it), the share found.

    python -m tests.bench.bench_placement [--frames N] [--seed K] [--slips SHARE]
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


def _override_scene(seed: int, kind: str, design, installed: list[str], rng: np.random.Generator):  # noqa: ANN001, ANN202
    """The scene of the first bench (issue 11): two installed boards per frame clearly off
    their marks (2-4 in, 5-10 deg), the rest laid as that bench laid them (up to 0.5 in and
    2 deg, no slips) and D435 depth at 0.05 px: the frames regression tests name by seed."""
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
    return scene.model_copy(update={"reported_pose": "nominal", "depth_subpixel_px": 0.05 if
                                    setting == "indoor" else None, "placement": PlacementSpec(
        crew=True, max_offset_in=0.5, max_angle_deg=2.0, max_end_shift_in=1.0, slip_share=0.0,
        overrides=overrides)})


def _scene(seed: int, kind: str, slips: float):  # noqa: ANN202
    setting = "outdoor" if kind == "outdoor" else "indoor"
    clutter = kind == "cluttered"
    rng = np.random.default_rng([seed, 13])
    scene = random_scene(seed, setting, clutter=clutter, people=int(clutter and rng.random() < 0.5))
    return scene.model_copy(update={"reported_pose": "nominal", "placement": PlacementSpec(
        crew=True, slip_share=slips)})


def bench_frame(design, workcell, seed: int, kind: str,  # noqa: ANN001, ANN201
                slips: float | None = 0.33):
    """The bench's frame of this seed, its pose calibrated from its own markers (None when
    calibration refuses it); ``slips`` None: the first bench's frame (:func:`_override_scene`)."""
    from appliance.perception.calibration import CalibrationError, calibrate
    from appliance.sim.render.frame import render_frame

    ids = design.ids()
    rng = np.random.default_rng([seed, 11])
    installed = sorted(ids) if rng.random() < 0.5 else sorted(
        rng.choice(ids, size=int(rng.integers(8, len(ids))), replace=False).tolist())
    if slips is None:
        scene = _override_scene(seed, kind, design, installed, rng)
    else:
        scene = _scene(seed, kind, slips)
    frame = render_frame(design, installed, scene, workcell)
    try:
        cal = calibrate(frame, workcell)
    except CalibrationError:
        return None
    frame.camera.T_camera_design = cal.T_camera_design.tolist()
    return frame


OFFSET_BINS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.01)
ANGLE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 10.01)


def _curve(points: list[tuple[float, bool]], bins: tuple[float, ...], unit: str) -> list[str]:
    """One line per bin: the share of boards in it reported misplaced."""
    out = []
    for lo, hi in zip(bins, bins[1:], strict=False):
        hit = [f for v, f in points if lo <= v < hi]
        share = f"{100 * sum(hit) / len(hit):5.1f} %" if hit else "    -  "
        out.append(f"  {lo:4.2f}-{min(hi, bins[-1] - 0.01):4.2f} {unit}: {share} flagged "
                   f"({sum(hit)}/{len(hit)})")
    return out


def main(argv: list[str] | None = None) -> None:
    """The figures on ``--frames`` frames from ``--seed`` on."""
    import cv2

    from appliance.agents.base import AgentChain
    from appliance.agents.geometric import GeometricBackend
    from appliance.design.importer import import_design
    from appliance.perception.pipeline import perceive
    from appliance.perception.settings import PlacementSettings
    from appliance.state.synthesis import synthesize
    from appliance.workcell import load_workcell

    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=45)
    ap.add_argument("--seed", type=int, default=7000)
    ap.add_argument("--slips", type=float, default=0.33, help="share of board groups slipped")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    tol = PlacementSettings()
    design = import_design("configs/designs/reference-frame.dxf")
    workcell = load_workcell()
    chain = AgentChain([GeometricBackend()])
    ids = design.ids()
    found = want = wrong = scored = refused = 0
    within: list[bool] = []  # truly within the tolerance: flagged?
    well_within: list[bool] = []
    by_offset: list[tuple[float, bool]] = []
    by_angle: list[tuple[float, bool]] = []
    missed: list[str] = []
    flagged: list[str] = []
    errors: list[str] = []
    off_err: list[float] = []
    reg_ms: list[float] = []
    kinds = ("clean", "cluttered", "outdoor")
    for k in range(args.frames):
        seed = args.seed + k
        frame = bench_frame(design, workcell, seed, kinds[k % 3], args.slips)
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
            if c.status == "occluded":
                continue
            right = (cid in truth["installed"] and cid not in bad) == (c.status == "installed")
            scored += 1
            wrong += int(not right)
            if not right:
                errors.append(f"{seed}:{cid}:{c.status}:{c.match_status}:{c.reason[:90]}")
            if visible.get(cid, 0.0) < MIN_VISIBLE or cid not in truth["installed"]:
                continue
            lay = placement[cid]
            off, ang = math.hypot(*lay["offset_in"]), abs(lay["angle_deg"])
            said = c.match_status == "misplaced"
            if ang <= tol.misplaced_angle_deg:
                by_offset.append((off, said))
            if off <= 0.5 * tol.misplaced_offset_in:
                by_angle.append((ang, said))
            if cid in bad:
                want += 1
                found += int(said)
                if not said:
                    missed.append(f"{seed}:{cid}:{c.match_status}:{off:.2f} in/{ang:.1f} deg")
                continue
            within.append(said)
            if off <= 0.75 * tol.misplaced_offset_in and ang <= 0.75 * tol.misplaced_angle_deg:
                well_within.append(said)
            if said:
                flagged.append(f"{seed}:{cid}:{off:.2f} in/{ang:.1f} deg:{c.reason[:70]}")
            ev = next(e for e in p.evidence if e.component_id == cid)
            got = getattr(ev, "offset_in", None)
            if got is not None and getattr(ev, "placement", "") == "on_footprint":
                true = lay["offset_in"]
                off_err.append(math.hypot(got[0] - true[0], got[1] - true[1]))
    print(f"placement_tolerance: {tol.misplaced_offset_in} in / {tol.misplaced_angle_deg} deg "
          "(perception.placement defaults; the truth is judged by the same rule)")
    print("detection_curve_offset (boards turned within the angle tolerance):")
    print("\n".join(_curve(by_offset, OFFSET_BINS, "in")))
    print("detection_curve_angle (boards shifted under half the offset tolerance):")
    print("\n".join(_curve(by_angle, ANGLE_BINS, "deg")))
    print(f"misplaced_detected: {100 * found / max(want, 1):.1f} % ({found}/{want} visible "
          "boards beyond the tolerance)")
    print(f"misplaced_false_at_default: {100 * sum(within) / max(len(within), 1):.2f} % "
          f"({sum(within)} of {len(within)} visible boards within the tolerance reported "
          "misplaced; near the line the measurement decides)")
    print(f"misplaced_false_well_within: {sum(well_within)} of {len(well_within)} (boards under "
          "0.75 of the tolerance; target 0)")
    print(f"placement_component_accuracy: {100 * (1 - wrong / max(scored, 1)):.2f} % "
          f"(misplaced counted as not installed; {wrong} wrong of {scored}; occluded left out)")
    if off_err:
        print(f"placement_offset_error_p50: {statistics.median(off_err):.2f} in "
              f"(measured vs true centre shift, boards within the tolerance)")
    if reg_ms:
        print(f"registration_time_p50: {statistics.median(reg_ms):.1f} ms/frame")
    print(f"calibration_refused: {refused} of {args.frames} frames (skipped)")
    for line in missed[:8]:
        print(f"  missed {line}")
    for line in flagged[:8]:
        print(f"  flagged {line}")
    for line in errors[:8]:
        print(f"  wrong {line}")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
