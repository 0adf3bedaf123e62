"""`framewright design import FILE.dxf|.btlx|.ifc --out DIR [--lumber 2x4]` (contracts.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from appliance.errors import BadInputError


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `design` command group."""
    design = sub.add_parser("design", help="design import: DXF/BTLx/IFC -> components.json + design.png")
    actions = design.add_subparsers(dest="design_command", metavar="ACTION")
    imp = actions.add_parser("import", help="import a wall (elevation DXF, BTLx or IFC)")
    imp.add_argument("dxf", type=Path, metavar="FILE", help="the wall: .dxf, .btlx or .ifc")
    imp.add_argument("--lumber", default=None, metavar="SIZE",
                     help="wall lumber (2x4, 2x6, metric 38x89 ...): beats the site "
                          "configuration and the drawing's text")
    imp.add_argument("--config", type=Path, default=None, metavar="site.yaml",
                     help="site configuration whose design_import settings apply")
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

    settings = None
    if args.config is not None:
        from appliance.config import load_config

        settings = load_config(args.config)[0].design_import
    design = import_design(args.dxf, settings, lumber=args.lumber)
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
        "lumber": design.construction_constants.get("lumber"),
        "lumber_source": design.construction_constants.get("lumber_source"),
        "member_lumber": {c.component_id: (c.model_extra or {}).get("lumber")
                          for c in design.components},
        "import_audit": design.construction_constants.get("import_audit", []),
        "components_json": str(out / "components.json"),
        "design_png": str(out / "design.png"),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{design.frame_id}: {len(design.components)} components -> "
              f"{summary['components_json']}, {summary['design_png']}")
        print(f"  {summary['units_decision']}")
        print(f"  lumber: {design.construction_constants.get('lumber_summary')}")
        for entry in summary["import_audit"]:
            if entry["code"] != "UNITS":
                print(f"  {entry['code']}: {entry['message']}")
    return 0
