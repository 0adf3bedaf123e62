"""Render time per 1280x720 synthetic frame (p50 CPU time of one thread, target < 0.5 s on one core).

Two regimes per setting: the live loop (the scene stays fixed, members change; the per-scene
static layer is cached) and a dataset run where every frame is a new scene (cache cold).
CPU time (time.process_time) is the figure; wall time is printed too (the machine is shared).
"""

from __future__ import annotations

import statistics
import time

from appliance.sim.render import render_frame, textures
from appliance.sim.scene import PlacementSpec, SceneSpec

CREW = PlacementSpec(crew=True)  # members as a crew lays them (bowed studs are drawn in pieces)


def _design():
    from tests.sim.test_render import reference_design

    return reference_design()


def _warm_textures() -> None:
    """Generate every texture tile once (a long dataset run has them all cached)."""
    for v in range(textures.VARIANTS):
        for fn in (textures.wood, textures.endgrain, textures.plywood, textures.steel,
                   textures.concrete, textures.tarp, textures.paint):
            fn(v)


def main() -> None:
    """Print p50 render time for clean indoor, cluttered indoor and outdoor scenes."""
    design = _design()
    ids = design.ids()
    _warm_textures()
    cases = {
        "clean_indoor": lambda s: SceneSpec(seed=s, placement=CREW),
        "cluttered_indoor": lambda s: SceneSpec(seed=s, clutter=True, people=2, placement=CREW),
        "outdoor": lambda s: SceneSpec(seed=s, setting="outdoor", placement=CREW),
    }
    for name, make in cases.items():
        render_frame(design, ids, make(100))
        for regime, seeds in (("", [0, 1, 0, 1, 0]), ("_new_scene", [200, 201, 202, 203, 204])):
            if not regime:
                render_frame(design, ids, make(0))  # live loop: this scene is already on screen
                render_frame(design, ids, make(1))
            cpu, wall = [], []
            for k, seed in enumerate(seeds):
                start_cpu, start_wall = time.process_time(), time.perf_counter()
                render_frame(design, ids[: 10 + 3 * k], make(seed))
                cpu.append(time.process_time() - start_cpu)
                wall.append(time.perf_counter() - start_wall)
            print(f"render_{name}{regime}_p50: {statistics.median(cpu):.3f} s (target < 0.5 s)")
            print(f"render_{name}{regime}_wall_p50: {statistics.median(wall):.3f} s (shared machine)")


if __name__ == "__main__":
    main()
