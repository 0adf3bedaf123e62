"""The configuration loader points errors at file, line and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from appliance.config import AppConfig, load_config, validate_file
from appliance.errors import ConfigError


def test_defaults_validate() -> None:
    config = AppConfig()
    assert config.team.robots[0].payload_kg == 11.0


def test_unknown_key_names_file_line_and_key(tmp_path: Path) -> None:
    path = tmp_path / "site.yaml"
    path.write_text("site_name: test\nteam:\n  robots:\n    - name: a\n      payload: 3\n")
    with pytest.raises(ConfigError) as info:
        validate_file(AppConfig, path)
    message = info.value.one_line()
    assert str(path) in message
    assert "line 5" in message
    assert "team.robots.0.payload" in message


def test_bad_value_points_at_its_line(tmp_path: Path) -> None:
    path = tmp_path / "site.yaml"
    path.write_text("site_name: test\nteam:\n  robots:\n    - name: a\n      payload_kg: -1\n")
    with pytest.raises(ConfigError) as info:
        validate_file(AppConfig, path)
    assert "line 5" in info.value.one_line()
    assert "greater than 0" in info.value.one_line()


def test_invalid_yaml_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "site.yaml"
    path.write_text("site_name: [unclosed\n")
    with pytest.raises(ConfigError) as info:
        validate_file(AppConfig, path)
    assert "\n" not in info.value.one_line()
    assert "invalid YAML" in info.value.one_line()


def test_shipped_site_config_loads(repo_root: Path) -> None:
    config, _ = load_config(repo_root / "configs" / "site.yaml")
    assert config.design.name.endswith((".dxf", ".json"))
