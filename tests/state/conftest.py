"""Rendered frames shared by the state tests (rendered once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from appliance.camera.frame import write_frame_dir
from appliance.design.model import save_design
from tests.fixtures.reference_frame import CRIPPLES_DOWN, KINGS, STUDS, provisional_design
from tests.state.synthetic import with_openings

PARTIAL = {"bottom_plate", *STUDS[:6], *KINGS, "window_1_trimmer_left_1", *CRIPPLES_DOWN}


@pytest.fixture(scope="session")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, set[str]]]:
    """(components.json, dataset folder, installed set per frame folder name)."""
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import random_scene

    design = with_openings(provisional_design())
    root = tmp_path_factory.mktemp("pss")
    design_path = root / "components.json"
    save_design(design, design_path)
    scenes = {
        "indoor_people": (PARTIAL, random_scene(11, "indoor", clutter=True, people=1)),
        "outdoor_full": (set(design.ids()), random_scene(12, "outdoor")),
    }
    truth = {}
    for name, (installed, scene) in scenes.items():
        write_frame_dir(render_frame(design, installed, scene), root / "data" / name)
        truth[name] = installed
    return design_path, root / "data", truth
