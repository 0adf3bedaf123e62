"""The worked examples of docs/canopen.md are valid robot descriptions, their drives' files carry what they need."""

from __future__ import annotations

import re

import pytest
import yaml

from appliance.execution.settings import ExecutionSettings
from drivers.cobots.canopen.axis import Axis
from drivers.cobots.canopen.descriptions import readable
from drivers.cobots.canopen.kinematics import kinematics_of
from drivers.cobots.canopen.network import eds_path
from tests.conftest import REPO

EXAMPLES = re.findall(r"```yaml\n(.*?)```", (REPO / "docs" / "canopen.md").read_text(), re.S)


@pytest.mark.parametrize("text", EXAMPLES, ids=["gantry", "arm"])
def test_a_worked_example_loads_solves_and_its_descriptions_have_every_object(text: str) -> None:
    settings = ExecutionSettings.model_validate(yaml.safe_load(text)["execution"])
    ((name, robot),) = settings.canopen.robots.items()
    kinematics = kinematics_of(robot)
    for axis_name, axis in zip(kinematics.names, kinematics.axes, strict=True):
        path, _ = readable(eds_path(axis.eds or settings.canopen.eds))
        Axis(axis_name, axis, path, settings.canopen.status_period_ms)  # raises MissingObject
    middle = [0.5 * (a.min + a.max) for a in kinematics.axes]
    pose = kinematics.forward(middle)
    assert kinematics.solve(pose, middle) == pytest.approx(middle, abs=0.5)
