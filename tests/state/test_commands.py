"""`framewright state` and `framewright eval pss` end to end on rendered frames."""

from __future__ import annotations

import json

from appliance.cli import main


def test_state_command_writes_state_rectangles_and_perception_image(rendered, tmp_path, capsys):
    design_path, data, truth = rendered
    out = tmp_path / "out"
    rc = main(["state", "--design", str(design_path), "--frame", str(data / "indoor_people"),
               "--out", str(out), "--json"])
    assert rc == 0
    state = json.loads((out / "state.json").read_text())
    assert json.loads(capsys.readouterr().out)["installed"] == state["installed"]
    assert set(state["installed"]) == truth["indoor_people"]
    assert {c["status"] for c in state["components"]} <= {"installed", "uninstalled"}
    assert len(state["components"]) == 27
    for key in ("component_id", "type", "bounding_box", "status", "match_status", "matched_to",
                "inference_type", "reason"):
        assert key in state["components"][0]
    assert json.loads((out / "rectangles.json").read_text())["rectangles"]
    assert (out / "perception.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "state.png").read_bytes()[:4] == b"\x89PNG"


def test_state_command_on_a_bad_frame_folder_exits_2_with_one_line(rendered, tmp_path, capsys):
    design_path, _, _ = rendered
    rc = main(["state", "--design", str(design_path), "--frame", str(tmp_path), "--out",
               str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "camera.json" in err


def test_eval_pss_reports_numbers_for_geometric_and_reasons_for_the_rest(rendered, capsys):
    design_path, data, _ = rendered
    rc = main(["eval", "pss", "--design", str(design_path), "--dataset", str(data),
               "--backends", "geometric,openai", "--json"])
    assert rc == 0
    table = json.loads(capsys.readouterr().out)
    assert table["frames"] == {"indoor": 1, "outdoor": 1}
    geo = table["backends"]["geometric"]
    for setting in ("indoor", "outdoor"):
        assert geo["M+F"][setting]["accuracy"] == 1.0
        assert geo["M+F"][setting]["exact_frames"] == 1.0
        assert geo["M+F"][setting]["false_installed"] == 0
        assert geo["Base"][setting]["accuracy"] is not None
    assert "not_run" in table["backends"]["openai"]
    assert "openai" in table["backends"]["openai"]["not_run"]


def test_eval_pss_table_text_shows_not_run_never_a_number(rendered, capsys):
    design_path, data, _ = rendered
    assert main(["eval", "pss", "--design", str(design_path), "--dataset", str(data),
                 "--backends", "geometric,llama_cpp"]) == 0
    text = capsys.readouterr().out
    row = next(line for line in text.splitlines() if line.startswith("llama_cpp"))
    assert "not run (" in row and "%" not in row
    assert "indoor M+F" in text
