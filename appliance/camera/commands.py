"""`framewright record`: write any camera's frames to a RealSense recording (.db3)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from appliance.errors import BadInputError

DEFAULT_LIVE_COUNT = 30


def register(sub: Any) -> None:
    """Add the `record` sub-command."""
    p = sub.add_parser(
        "record",
        help="record frames to a RealSense .db3 (plays back like a live camera)",
        description=(
            "Record frame folders, or the camera a site configuration names, to a librealsense "
            "recording (software_device + recorder). T_camera_design and truth go to FILE.db3.json."
        ),
    )
    p.add_argument("--out", required=True, type=Path, help="the recording to write (FILE.db3)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--frames", type=Path, help="a frame folder or a folder of frame folders")
    src.add_argument("--config", type=Path, help="site.yaml whose camera is recorded")
    p.add_argument("--count", type=int, default=None,
                   help=f"frames to record (default: all frames of a folder or recording, "
                        f"{DEFAULT_LIVE_COUNT} from a live or simulated camera)")
    p.add_argument("--fps", type=int, default=30, help="nominal rate written to the recording")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run_record)


def _design(path: Path) -> Any:
    """The design a configuration names (DXF through the importer, or components.json)."""
    from appliance.design.model import load_design

    if path.suffix.lower() in (".dxf", ".btlx", ".ifc"):
        from appliance.design.importer import import_design

        return import_design(path)
    return load_design(path)


def build_order(design: Any) -> list[str]:
    """A valid build order: every component after its prerequisites, ties in design order."""
    ids = list(design.ids())
    pending = {c.component_id: set(c.prerequisites) & set(ids) for c in design.components}
    order: list[str] = []
    while pending:
        ready = [i for i in ids if i in pending and not pending[i]]
        if not ready:  # a cycle: fall back to design order for the rest
            ready = [i for i in ids if i in pending]
        for cid in ready:
            order.append(cid)
            del pending[cid]
        for deps in pending.values():
            deps.difference_update(ready)
    return order


def _camera(args: argparse.Namespace, count: list[int | None]) -> Any:
    from appliance.camera.registry import open_camera
    from appliance.camera.settings import FolderCamera

    if args.frames is not None:
        return open_camera(FolderCamera(path=args.frames))
    from appliance.config import load_config

    config, _base = load_config(args.config)
    settings = config.camera
    if settings.type in ("folder", "recording") and not Path(settings.path).is_absolute():
        settings = settings.model_copy(update={"path": args.config.resolve().parent / settings.path})
    if settings.type in ("sim", "realsense") and count[0] is None:
        count[0] = DEFAULT_LIVE_COUNT
    if settings.type != "sim":
        return open_camera(settings)
    design = _design(config.design)
    order = build_order(design)
    total = max(count[0] or 1, 1)
    state = {"k": 0}

    def installed() -> list[str]:
        """Frame k of N shows the first (k+1)/N of the build order."""
        k = state["k"]
        state["k"] += 1
        return order[: round(len(order) * (k + 1) / total)]

    return open_camera(settings, design=design, installed_source=installed)


def run_record(args: argparse.Namespace) -> int:
    """Read frames from the source camera and write them with the software-device recorder."""
    from appliance.camera.errors import CameraUnavailableError, EndOfStreamError

    if args.count is not None and args.count < 1:
        raise BadInputError("--count", "must be at least 1")
    if not 1 <= args.fps <= 90:
        raise BadInputError("--fps", "must be between 1 and 90")
    count: list[int | None] = [args.count]
    camera = _camera(args, count)
    try:
        camera.open()
    except CameraUnavailableError as exc:
        raise BadInputError(args.frames or args.config, exc.reason) from None

    def frames() -> Any:
        n = 0
        while count[0] is None or n < count[0]:
            try:
                yield camera.read(timeout_s=5.0)
            except EndOfStreamError:
                return
            n += 1

    from drivers.realsense.recorder import record_frames

    try:
        summary = record_frames(frames(), args.out, fps=args.fps, source=camera.name)
    finally:
        camera.close()
    if args.json:
        print(json.dumps(summary.as_dict()))
    else:
        print(f"recorded {summary.frames} frames ({summary.width}x{summary.height}) to "
              f"{summary.path} ({summary.bytes / 1e6:.1f} MB); camera pose in {summary.sidecar}")
    return 0
