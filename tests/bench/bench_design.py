"""Design import time on one core: the reference drawing, and a ~300-member wall as DXF,
as BTLx (written by compas_timber) and as IFC (written with ifcopenshell)."""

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
    from tests.design.models import write_btlx, write_ifc

    import_design(REFERENCE)  # warm caches and lazy imports
    ref = _time(lambda: import_design(REFERENCE), 5)
    print(f"design_import_reference: {ref:.3f} s (target < 0.5 s, 27 components)")
    with tempfile.TemporaryDirectory() as tmp:
        spec = long_wall(12)
        path = write_drawing(build_wall(spec), Path(tmp) / "long-wall.dxf",
                             DrawingStyle(lumber_note="2x6 SPF @ 16 in O.C.", ply_layers=False))
        count = len(import_design(path).components)
        big = _time(lambda: import_design(path), 3)
        print(f"design_import_300_members_dxf: {big:.3f} s (target < 1 s, {count} components)")
        btlx = write_btlx(spec, 5.5, Path(tmp) / "long-wall.btlx")
        count = len(import_design(btlx).components)
        t = _time(lambda: import_design(btlx), 3)
        print(f"design_import_300_members_btlx: {t:.3f} s (target < 1 s, {count} components)")
        ifc = write_ifc(spec, 5.5, Path(tmp) / "long-wall.ifc")
        count = len(import_design(ifc).components)
        t = _time(lambda: import_design(ifc), 3)
        print(f"design_import_300_members_ifc: {t:.3f} s (target < 3 s, {count} components)")


if __name__ == "__main__":
    main()
