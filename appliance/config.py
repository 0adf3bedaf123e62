"""Configuration: pydantic models for every setting and one loader with line-precise errors.

Each subsystem owns its section model in its own ``settings.py``; this module composes them
into :class:`AppConfig` and loads YAML files, pointing errors at file, line and key. The file
loading itself (and where the packaged configs live) is :mod:`appliance.configfile`, which
every subsystem may use without importing the whole configuration.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import ConfigDict, Field

from appliance.agents.settings import AgentsSettings
from appliance.camera.settings import CameraSettings, default_camera
from appliance.configfile import (  # noqa: F401  (re-exported: the loader's public names)
    CONFIGS_DIR,
    DATA_DIR,
    PACKAGE_ROOT,
    REPO_ROOT,
    Strict,
    read_yaml,
    validate_file,
)
from appliance.design.settings import DesignSettings
from appliance.execution.settings import ExecutionSettings
from appliance.fleet.settings import FleetSettings
from appliance.perception.settings import PerceptionSettings
from appliance.planning.settings import TeamSettings
from appliance.service.settings import ServiceSettings
from appliance.state.settings import StateSettings


class AppConfig(Strict):
    """The whole appliance: what `framewright run` reads (configs/site.yaml by default)."""

    model_config = ConfigDict(extra="forbid", title="Framewright site configuration")

    site_name: str = Field("framewright", description="Name shown on the status page", max_length=80)
    design: Path = Field(
        Path("designs/reference-frame.dxf"),
        description="DXF or components.json in force at start (relative to the config file)",
    )
    workcell: Path | None = Field(
        None, description="workcell.yaml (markers, table, camera pose), relative to the config "
        "file; default the packaged configs/workcell.yaml")
    design_import: DesignSettings = Field(default_factory=DesignSettings)
    camera: CameraSettings = Field(default_factory=default_camera)
    perception: PerceptionSettings = Field(default_factory=PerceptionSettings)
    agents: AgentsSettings = Field(default_factory=AgentsSettings)
    state: StateSettings = Field(default_factory=StateSettings)
    team: TeamSettings = Field(default_factory=TeamSettings)
    execution: ExecutionSettings = Field(default_factory=ExecutionSettings)
    service: ServiceSettings = Field(default_factory=ServiceSettings)
    fleet: FleetSettings = Field(default_factory=FleetSettings)


def load_config(path: Path | None = None) -> tuple[AppConfig, Path]:
    """Load the site configuration; relative paths in it resolve against its folder."""
    if path is None:
        path = CONFIGS_DIR / "site.yaml"
    config = validate_file(AppConfig, path)
    base = path.resolve().parent
    if not config.design.is_absolute():
        config.design = (base / config.design).resolve()
    if config.workcell is not None and not config.workcell.is_absolute():
        config.workcell = (base / config.workcell).resolve()
    return config, base
