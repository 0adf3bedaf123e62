"""Design import time on one core (CPU seconds): the reference drawing, and a ~300-member
wall as DXF, as BTLx (written by compas_timber) and as IFC (written with ifcopenshell)."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

REFERENCE = Path(__file__).resolve().parents[2] / "configs" / "designs" / "reference-frame.dxf"


def _time(fn, repeats: int) -> str:
    """'0.30 s CPU (wall 0.31 s; ...': median CPU seconds of this process (the one core's
    work; a box shared with other jobs stretches the wall time, not this) and wall time."""
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return f"{statistics.median(cpu):.3f} s CPU (wall {statistics.median(wall):.3f} s;"


def main() -> None:
    """Print import times with their targets."""
    from appliance.design.authoring import DrawingStyle, write_drawing
    from appliance.design.importer import import_design
    from appliance.design.walls import build_wall, long_wall
    from tests.design.models import write_btlx, write_ifc

    import_design(REFERENCE)  # warm caches and lazy imports
    ref = _time(lambda: import_design(REFERENCE), 5)
    print(f"design_import_reference: {ref} target < 0.5 s, 27 components)")
    with tempfile.TemporaryDirectory() as tmp:
        spec = long_wall(12)
        path = write_drawing(build_wall(spec), Path(tmp) / "long-wall.dxf",
                             DrawingStyle(lumber_note="2x6 SPF @ 16 in O.C.", ply_layers=False))
        count = len(import_design(path).components)
        big = _time(lambda: import_design(path), 3)
        print(f"design_import_300_members_dxf: {big} target < 1 s, {count} components)")
        btlx = write_btlx(spec, 5.5, Path(tmp) / "long-wall.btlx")
        count = len(import_design(btlx).components)
        t = _time(lambda: import_design(btlx), 3)
        print(f"design_import_300_members_btlx: {t} target < 1 s, {count} components)")
        ifc = write_ifc(spec, 5.5, Path(tmp) / "long-wall.ifc")
        count = len(import_design(ifc).components)
        t = _time(lambda: import_design(ifc), 3)
        print(f"design_import_300_members_ifc: {t} target < 3 s, {count} components)")


if __name__ == "__main__":
    main()
