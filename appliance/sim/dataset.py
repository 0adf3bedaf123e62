"""The paper's evaluation set in shape: indoor (clean + cluttered) and outdoor RGB-D frames."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from appliance.camera.frame import write_frame_dir
from appliance.design.model import Design
from appliance.sim.buildorder import draw_state
from appliance.sim.render import render_frame
from appliance.sim.scene import MarkerCover, PlacementSpec, PoseError, SceneSpec, random_scene
from appliance.workcell import Workcell, load_workcell


def plan_dataset(design: Design, indoor: int = 200, outdoor: int = 100,
                 seed: int = 0) -> list[dict[str, Any]]:
    """What every frame will show: name, setting, clutter, people, installed set, scene seed."""
    rng = np.random.default_rng([seed, 11])
    plan: list[dict[str, Any]] = []
    n_clean = (indoor + 1) // 2
    kinds = [("indoor", False)] * n_clean + [("indoor", True)] * (indoor - n_clean)
    kinds += [("outdoor", False)] * outdoor
    for index, (setting, clutter) in enumerate(kinds):
        installed, origin = draw_state(design, rng)
        people = int(rng.choice([0, 1, 1, 2])) if clutter else 0
        style = "cluttered" if clutter else "clean"
        plan.append({
            "name": f"{index:04d}_{setting}_{style}",
            "setting": setting, "clutter": clutter, "people": people,
            "installed": installed, "origin": origin,
            "scene_seed": int(rng.integers(0, 2**31 - 1)),
        })
    return plan


#: what camera.json carries: the nominal pose of a fresh mounting, a stale calibration
#: (slightly wrong), or the calibration from before the camera was bumped
POSE_SOURCES = (("nominal", 0.5), ("stale", 0.35), ("bumped", 0.15))
#: share of frames with calibration markers covered, per kind of frame
COVER_SHARE = {"clean": 0.15, "cluttered": 0.4, "outdoor": 0.25}
COVER_COUNTS = ((1, 0.45), (2, 0.30), (3, 0.17), (4, 0.08))


def pose_condition(source: str, rng: np.random.Generator) -> dict[str, Any]:
    """SceneSpec fields for what camera.json carries: "true" (an oracle), "nominal", "stale"
    (a calibration a few mm / tenths of a degree off) or "bumped" (centimetres, a degree)."""
    if source in ("true", "nominal"):
        return {"reported_pose": source}
    shift, turn = (0.006, 0.2) if source == "stale" else (0.03, 1.2)
    error = PoseError(shift_m=tuple(float(v) for v in rng.normal(0, shift, 3)),  # type: ignore[arg-type]
                      rotation_deg=tuple(float(v) for v in rng.normal(0, turn, 3)))  # type: ignore[arg-type]
    return {"reported_pose": "error", "pose_error": error}


def site_conditions(scene: SceneSpec, marker_ids: list[int], kind: str,
                    rng: np.random.Generator) -> tuple[SceneSpec, str]:
    """The scene as a site sees it: crew placement error, the pose camera.json would carry
    (nominal, stale or from before a bump) and, on some frames, markers covered; and which
    pose source it is."""
    source = str(rng.choice([s for s, _ in POSE_SOURCES], p=[p for _, p in POSE_SOURCES]))
    update = pose_condition(source, rng)
    covers: list[MarkerCover] = []
    if marker_ids and rng.random() < COVER_SHARE[kind]:
        count = int(rng.choice([c for c, _ in COVER_COUNTS], p=[p for _, p in COVER_COUNTS]))
        for mid in rng.permutation(marker_ids)[:count]:
            covers.append(MarkerCover(marker_id=int(mid), share=float(rng.uniform(0.35, 1.0)),
                                      kind=str(rng.choice(["rag", "board", "glove"]))))  # type: ignore[arg-type]
    return scene.model_copy(update=update | {
        "placement": PlacementSpec(crew=True), "covers": covers}), source


def make_dataset(design: Design, out_dir: str | Path, indoor: int = 200, outdoor: int = 100,
                 seed: int = 0, workcell: Workcell | None = None,
                 progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Render the dataset: one frame folder per frame (contracts.md + truth.json), an index."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    workcell = workcell or load_workcell()
    plan = plan_dataset(design, indoor, outdoor, seed)
    for i, item in enumerate(plan):
        scene = random_scene(item["scene_seed"], item["setting"], item["clutter"], item["people"])
        kind = "outdoor" if item["setting"] == "outdoor" else (
            "cluttered" if item["clutter"] else "clean")
        scene, source = site_conditions(scene, [m.id for m in workcell.markers], kind,
                                np.random.default_rng([seed, 13, i]))
        frame = render_frame(design, item["installed"], scene, workcell)
        assert frame.truth is not None
        frame.truth["origin"] = item["origin"]
        frame.truth["pose_source"] = source
        write_frame_dir(frame, out / item["name"])
        if progress:
            progress(i + 1, len(plan))
    index = {"design": design.frame_id, "seed": seed, "indoor": indoor, "outdoor": outdoor,
             "frames": [{k: v for k, v in item.items() if k != "installed"} | {"installed": len(item["installed"])}
                        for item in plan]}
    (out / "dataset.json").write_text(json.dumps(index, indent=1) + "\n")
    return plan


class ProgressBar:
    """A one-line progress bar on stderr (redrawn in place on a terminal, every 10% otherwise)."""

    def __init__(self, label: str = "frames", stream: Any = None) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.start = time.monotonic()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.last_decile = -1

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total`` items."""
        decile = done * 10 // max(total, 1)
        if not self.tty and decile == self.last_decile and done != total:
            return
        self.last_decile = decile
        elapsed = time.monotonic() - self.start
        rate = elapsed / max(done, 1)
        eta = rate * (total - done)
        filled = int(30 * done / max(total, 1))
        bar = "#" * filled + "." * (30 - filled)
        line = f"[{bar}] {done}/{total} {self.label}  {rate:.2f} s each  eta {eta:.0f} s"
        end = "\n" if (done == total or not self.tty) else ""
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()
