"""Write configs/designs/reference-frame.dxf, the shop drawing of the reference frame.

Run with: .venv/bin/python configs/designs/generate_reference.py
(reference-frame.md: "Gable Wall Framing - Frame 1", 27 components).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from appliance.design.authoring import DrawingStyle, write_drawing  # noqa: E402
from appliance.design.walls import build_wall, reference_wall  # noqa: E402


def main() -> None:
    """Plates, openings and braces as closed LWPOLYLINEs; studs as split LINEs; annotated."""
    style = DrawingStyle(
        units="inch",
        kinds={"plate": "lwpolyline", "stud": "lines", "opening": "lines", "header": "lwpolyline",
               "brace": "lwpolyline"},
        split_lines=True,
        annotate=True,
    )
    members = build_wall(reference_wall())
    out = write_drawing(members, HERE / "reference-frame.dxf", style)
    print(f"wrote {out} ({len(members)} member outlines)")


if __name__ == "__main__":
    main()
