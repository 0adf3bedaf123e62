"""`framewright run --validate-config` and bad configuration."""

from __future__ import annotations

from appliance.cli import main
from appliance.service.runner import set_store_aside
from appliance.state.store import Store


def test_validate_config_accepts_the_embedded_default(capsys):
    assert main(["run", "--validate-config"]) == 0
    assert "valid" in capsys.readouterr().out


def test_bad_service_setting_exits_2_with_file_line_and_key(tmp_path, capsys):
    cfg = tmp_path / "site.yaml"
    cfg.write_text("site_name: x\nservice:\n  loop_hz: -3\n")
    assert main(["run", "--config", str(cfg), "--validate-config"]) == 2
    err = capsys.readouterr().err.strip()
    assert "site.yaml" in err and "line 3" in err and "service.loop_hz" in err
    assert len(err.splitlines()) == 1


def test_fresh_start_keeps_the_old_store_aside(tmp_path):
    path = tmp_path / "fw.db"
    store = Store(path)
    store.add_event("fault", "fault", "x")
    store.close()
    kept = set_store_aside(path)
    assert kept is not None and not path.exists()
    assert Store(kept).events()[0]["message"] == "x"
