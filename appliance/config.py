"""Configuration: pydantic models for every setting and one loader with line-precise errors.

Each subsystem owns its section model in its own ``settings.py``; this module composes them
into :class:`AppConfig` and loads YAML files, pointing errors at file, line and key.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from appliance.errors import ConfigError

PACKAGE_ROOT = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_ROOT.parent
#: package data: configs/ and models/ ship inside the package (appliance/data/ links to them in
#: a checkout), so an installed box never reads a repository
DATA_DIR = PACKAGE_ROOT / "data"
CONFIGS_DIR = Path(os.environ.get("FRAMEWRIGHT_CONFIGS", DATA_DIR / "configs"))

M = TypeVar("M", bound=BaseModel)


class Strict(BaseModel):
    """Base for settings models: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid")


def _key_lines(node: yaml.Node, path: tuple[Any, ...], out: dict[tuple[Any, ...], int]) -> None:
    """Record the 1-based line of every key / item path in a composed YAML node tree."""
    out[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            key = key_node.value
            out[path + (key,)] = key_node.start_mark.line + 1
            _key_lines(value_node, path + (key,), out)
            out[path + (key,)] = key_node.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            _key_lines(item, path + (index,), out)


def read_yaml(path: Path) -> tuple[Any, dict[tuple[Any, ...], int]]:
    """Parse a YAML file; return its data and a map from key path to line number."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(path, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(path, "not a UTF-8 text file") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark else "?"
        raise ConfigError(path, f"line {line}: invalid YAML: {exc.problem}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, f"invalid YAML: {exc}") from None
    lines: dict[tuple[Any, ...], int] = {}
    if node is not None:
        _key_lines(node, (), lines)
    return data, lines


def _line_for(loc: tuple[Any, ...], lines: dict[tuple[Any, ...], int]) -> int | None:
    """The line of the deepest existing prefix of a pydantic error location."""
    path = tuple(loc)
    while path:
        if path in lines:
            return lines[path]
        path = path[:-1]
    return lines.get(())


def validate_file(model: type[M], path: Path) -> M:
    """Load ``path`` as YAML and validate it against ``model``; one-line errors on failure."""
    data, lines = read_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, "line 1: expected a mapping of settings at the top level")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        err = errors[0]  # an unknown key is usually the misspelling behind the other errors
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        key = ".".join(str(p) for p in loc) or "(top level)"
        line = _line_for(loc, lines)
        where = f"line {line}: " if line else ""
        more = f" (and {len(exc.errors()) - 1} more)" if len(exc.errors()) > 1 else ""
        raise ConfigError(path, f"{where}{key}: {err['msg']}{more}") from None


# Section models are owned by their subsystems and imported here.
from appliance.agents.settings import AgentsSettings  # noqa: E402
from appliance.camera.settings import CameraSettings, default_camera  # noqa: E402
from appliance.design.settings import DesignSettings  # noqa: E402
from appliance.execution.settings import ExecutionSettings  # noqa: E402
from appliance.fleet.settings import FleetSettings  # noqa: E402
from appliance.perception.settings import PerceptionSettings  # noqa: E402
from appliance.planning.settings import TeamSettings  # noqa: E402
from appliance.service.settings import ServiceSettings  # noqa: E402
from appliance.state.settings import StateSettings  # noqa: E402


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
