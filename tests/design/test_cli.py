"""`framewright design import` writes components.json and design.png; bad input exits 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from appliance.cli import main
from appliance.design.model import TYPE_COLORS, load_design

REPO = Path(__file__).resolve().parents[2]
REFERENCE = REPO / "configs" / "designs" / "reference-frame.dxf"


def test_import_writes_components_json_and_design_png(tmp_path, capsys):
    assert main(["design", "import", str(REFERENCE), "--out", str(tmp_path / "out"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["components"] == 27 and summary["openings"] == ["window_1"]
    design = load_design(tmp_path / "out" / "components.json")
    assert len(design.components) == 27
    img = cv2.imread(str(tmp_path / "out" / "design.png"))[:, :, ::-1]
    colours = {tuple(int(v) for v in px) for px in img.reshape(-1, 3)[::7]}
    for ctype in ("stud", "top_plate", "bottom_plate", "header", "king_stud", "trimmer", "cripple", "sill_plate"):
        assert TYPE_COLORS[ctype] in colours, ctype


def test_bad_input_exits_2_with_one_line_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "broken.dxf"
    bad.write_text("0\nSECTION\n2\nENTITIES\n0\nLINE\n")
    assert main(["design", "import", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err
    assert not (tmp_path / "out" / "components.json").exists()


def test_cli_runs_as_a_separate_process(tmp_path):
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "appliance.cli", "design", "import", str(REFERENCE),
                           "--out", str(out), "--json"], capture_output=True, text=True, cwd=REPO,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["frame_id"] == "Gable Wall Framing - Frame 1"
    assert (out / "design.png").stat().st_size > 1000
    bad = subprocess.run([sys.executable, "-m", "appliance.cli", "design", "import",
                          str(tmp_path / "missing.dxf"), "--out", str(out)], capture_output=True,
                         text=True, cwd=REPO, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().endswith("missing.dxf: no such file")


def test_design_image_transform_maps_design_corners_into_the_image(tmp_path):
    from appliance.design.image import design_image_transform, render_design_image
    from appliance.design.importer import import_design

    design = import_design(REFERENCE)
    t = design_image_transform(design)
    img = render_design_image(design, t)
    assert img.shape == (t.height, t.width, 3) and img.dtype == np.uint8
    corners = t.to_px(np.array([[0, 0], [240, 97.125]]))
    assert np.allclose(corners, [[40, t.height - 40], [t.width - 40, 40]], atol=1)
    stud = design.by_id()["stud_5"].geometry.center
    x, y = np.round(t.to_px(np.array([stud]))[0]).astype(int)
    assert tuple(img[y + 30, x]) == TYPE_COLORS["stud"]


def test_lumber_option_and_site_configuration_set_the_depth_and_are_printed(tmp_path, capsys):
    out = tmp_path / "o4"
    assert main(["design", "import", str(REFERENCE), "--out", str(out), "--lumber", "2x4"]) == 0
    printed = capsys.readouterr().out
    assert "2x4 (command_line)" in printed and "LUMBER_WALL" in printed
    stud = load_design(out / "components.json").by_id()["stud_1"]
    assert stud.geometry.z_range == [0.0, 3.5]
    assert stud.model_extra["lumber"] == {"size": "2x4", "depth_in": 3.5, "source": "command_line"}
    site = tmp_path / "site.yaml"
    site.write_text("design_import:\n  lumber: 38x89\n")
    assert main(["design", "import", str(REFERENCE), "--out", str(out), "--config", str(site),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["lumber"], summary["lumber_source"]) == ("38x89", "site_config")
    assert summary["member_lumber"]["stud_1"]["source"] == "site_config"
    assert [e["code"] for e in summary["import_audit"]][0] == "UNITS"


def test_bad_lumber_size_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "o5"
    assert main(["design", "import", str(REFERENCE), "--out", str(out), "--lumber", "2x5"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--lumber" in err and "2x5" in err
    assert not out.exists()
