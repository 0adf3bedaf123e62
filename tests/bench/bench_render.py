"""Render time per 1280x720 synthetic frame (p50 CPU time of one thread, target < 0.5 s on one core)."""

from __future__ import annotations

import statistics
import time

from appliance.sim.render import render_frame
from appliance.sim.scene import SceneSpec


def _design():
    from tests.sim.test_render import reference_design

    return reference_design()


def main() -> None:
    """Print p50 render time for clean indoor, cluttered indoor and outdoor scenes."""
    design = _design()
    ids = design.ids()
    cases = {
        "clean_indoor": lambda s: SceneSpec(seed=s),
        "cluttered_indoor": lambda s: SceneSpec(seed=s, clutter=True, people=2),
        "outdoor": lambda s: SceneSpec(seed=s, setting="outdoor"),
    }
    for name, make in cases.items():
        render_frame(design, ids, make(100))  # texture tiles are generated once, then cached
        times = []
        for seed in range(5):
            scene = make(seed % 2)  # texture variants repeat, as in a long dataset run
            start = time.process_time()
            render_frame(design, ids[: 10 + 3 * seed], scene)
            times.append(time.process_time() - start)
        p50 = statistics.median(times)
        print(f"render_{name}_p50: {p50:.3f} s (target < 0.5 s)")


if __name__ == "__main__":
    main()
