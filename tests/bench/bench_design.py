"""Design import time: the reference drawing and a generated ~300-member wall (one core)."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

REFERENCE = Path(__file__).resolve().parents[2] / "configs" / "designs" / "reference-frame.dxf"


def _time(fn, repeats: int) -> float:
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs)


def main() -> None:
    """Print import times with their targets."""
    from appliance.design.authoring import DrawingStyle, write_drawing
    from appliance.design.importer import import_design
    from appliance.design.walls import build_wall, long_wall

    import_design(REFERENCE)  # warm caches and lazy imports
    ref = _time(lambda: import_design(REFERENCE), 5)
    print(f"design_import_reference: {ref:.3f} s (target < 0.5 s, 27 components)")
    with tempfile.TemporaryDirectory() as tmp:
        members = build_wall(long_wall(12))
        path = write_drawing(members, Path(tmp) / "long-wall.dxf",
                             DrawingStyle(lumber_note="2x6 SPF @ 16 in O.C."))
        count = len(import_design(path).components)
        big = _time(lambda: import_design(path), 3)
    print(f"design_import_300_members: {big:.3f} s (target < 3 s, {count} components)")


if __name__ == "__main__":
    main()
