"""Shared perception fixtures: the reference design and small ray-cast frames built in code."""

from __future__ import annotations

import pytest

from tests.fixtures.reference_frame import provisional_design
from tests.perception.synth import camera_pose, render

MISSING = {"stud_3", "window_1_header_layer_2", "window_1_cripple_up_2"}


@pytest.fixture(scope="session")
def design():
    return provisional_design()


@pytest.fixture(scope="session")
def installed(design):
    return {c.component_id for c in design.components} - MISSING


@pytest.fixture(scope="session")
def frame(design, installed):
    return render(design, installed, T=camera_pose(3.7, tilt_deg=3, yaw_deg=1.5), seed=1)


@pytest.fixture(scope="session")
def occluded_frame(design, installed):
    return render(design, installed, T=camera_pose(3.7, tilt_deg=3, yaw_deg=1.5), seed=2,
                  occluder=(180, 20, 200, 60))
