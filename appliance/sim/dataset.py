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
from appliance.sim.scene import random_scene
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
        frame = render_frame(design, item["installed"], scene, workcell)
        assert frame.truth is not None
        frame.truth["origin"] = item["origin"]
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
