"""`framewright design import FILE.dxf --out DIR` (contracts.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from appliance.errors import BadInputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `design` command group."""
    design = sub.add_parser("design", help="design import: DXF -> components.json + design.png")
    actions = design.add_subparsers(dest="design_command", metavar="ACTION")
    imp = actions.add_parser("import", help="import a wall elevation DXF")
    imp.add_argument("dxf", type=Path, metavar="FILE.dxf", help="the wall drawing")
    imp.add_argument("--out", type=Path, required=True, metavar="DIR",
                     help="folder for components.json and design.png (created if missing)")
    imp.add_argument("--json", action="store_true", help="print a summary as one JSON document")
    imp.set_defaults(func=run_import)
    design.set_defaults(func=lambda _args: (design.print_help(), 2)[1])


def run_import(args: argparse.Namespace) -> int:
    """Import the drawing and write components.json and design.png into --out."""
    from appliance.design.image import write_design_image
    from appliance.design.importer import import_design
    from appliance.design.model import save_design

    design = import_design(args.dxf)
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInputError(out, f"cannot create output folder: {exc.strerror or exc}") from None
    try:
        save_design(design, out / "components.json")
        write_design_image(design, out / "design.png")
    except OSError as exc:
        raise BadInputError(out, f"cannot write: {exc.strerror or exc}") from None
    counts: dict[str, int] = {}
    for c in design.components:
        counts[c.type] = counts.get(c.type, 0) + 1
    summary = {
        "frame_id": design.frame_id,
        "components": len(design.components),
        "types": counts,
        "openings": sorted({str(c.model_extra.get("opening")) for c in design.components
                            if c.model_extra and c.model_extra.get("opening")}),
        "units_decision": design.construction_constants.get("units_decision"),
        "components_json": str(out / "components.json"),
        "design_png": str(out / "design.png"),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{design.frame_id}: {len(design.components)} components -> "
              f"{summary['components_json']}, {summary['design_png']}")
        print(f"  {summary['units_decision']}")
    return 0
