"""A site's recording becomes an accuracy figure: record, label on the page, eval pss.

A synthetic recording (real librealsense .db3, `framewright record`'s recorder) of two
frames; the labelling page in headless Chromium (Debian's, through selenium and
chromedriver) marks a frame by hand; labels from the frames' truth are scored by
`framewright eval pss --recording --labels`.
"""

from __future__ import annotations

import json

import pytest

from appliance.cli import main
from appliance.design.model import save_design
from appliance.label.session import Labels, LabelSession, write_labels
from tests.browser import HAVE_BROWSER, chrome
from tests.fixtures.reference_frame import STUDS, provisional_design

DESIGN = provisional_design()
PARTIAL = {"bottom_plate", *STUDS[:5]}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(components.json, recording, truth per frame number)."""
    from appliance.sim.render.frame import render_frame
    from appliance.sim.scene import PlacementSpec, random_scene
    from drivers.realsense.recorder import record_frames

    root = tmp_path_factory.mktemp("label")
    design_path = root / "components.json"
    save_design(DESIGN, design_path)
    frames = []
    for seed, installed in ((41, PARTIAL), (42, set(DESIGN.ids()))):
        scene = random_scene(seed, "indoor").model_copy(update={
            "placement": PlacementSpec(crew=True)})
        frames.append(render_frame(DESIGN, installed, scene))
    record_frames(frames, root / "site.db3", fps=5)
    sidecar = json.loads((root / "site.db3.json").read_text())
    truth = {f["frame_number"]: set(f["truth"]["installed"]) for f in sidecar["frames"]}
    return design_path, root / "site.db3", truth


def _labels_from_truth(truth: dict[int, set[str]], unclear: str | None = None) -> Labels:
    frames = {}
    for number, installed in truth.items():
        marks = {c: "installed" if c in installed else "not_installed" for c in DESIGN.ids()}
        if unclear:
            marks[unclear] = "unclear"
        frames[str(number)] = marks
    return Labels(recording="site.db3", design=DESIGN.frame_id, frames=frames)


def test_labels_from_truth_score_the_recording(recorded, tmp_path, capsys):
    design_path, recording, truth = recorded
    labels = tmp_path / "labels.json"
    write_labels(labels, _labels_from_truth(truth, unclear="stud_9"))
    code = main(["eval", "pss", "--design", str(design_path), "--recording", str(recording),
                 "--labels", str(labels), "--backends", "geometric", "--json", "--quiet"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"]["indoor"] == 2
    cell = result["backends"]["geometric"]["M+F"]["indoor"]
    assert cell["accuracy"] >= 0.95, cell
    # wrong labels are scored as wrong: everything marked installed in the partial frame
    wrong = _labels_from_truth(truth)
    first = min(truth)
    wrong.frames[str(first)] = {c: "installed" for c in DESIGN.ids()}
    write_labels(labels, wrong)
    main(["eval", "pss", "--design", str(design_path), "--recording", str(recording),
          "--labels", str(labels), "--backends", "geometric", "--json", "--quiet",
          "--max-frames", "1"])
    worse = json.loads(capsys.readouterr().out)["backends"]["geometric"]["M+F"]["indoor"]
    assert worse["accuracy"] < cell["accuracy"] - 0.3


@pytest.mark.parametrize("content, problem", [
    ("not json", "unreadable labels file"),
    ('{"format": "framewright-labels", "frames": {"1": {"stud_99": "installed"}}}',
     "unknown component"),
    ('{"format": "framewright-labels", "frames": {"1": {"stud_1": "maybe"}}}', "is not one of"),
])
def test_bad_labels_file_is_one_line_and_exit_2(recorded, tmp_path, capsys, content, problem):
    design_path, recording, _ = recorded
    labels = tmp_path / "bad.json"
    labels.write_text(content)
    code = main(["eval", "pss", "--design", str(design_path), "--recording", str(recording),
                 "--labels", str(labels), "--backends", "geometric", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "bad.json" in err and problem in err
    assert labels.read_text() == content  # nothing stored is touched


@pytest.mark.skipif(not HAVE_BROWSER, reason="Debian chromium and chromium-driver are not installed")
def test_label_page_in_headless_chromium(recorded, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    from appliance.label.app import create_label_app
    from appliance.service.runner import start_http

    design_path, recording, truth = recorded
    labels_path = tmp_path / "labels.json"
    session = LabelSession.load(DESIGN, recording, labels_path)
    server = start_http(create_label_app(session), "127.0.0.1", 0)
    driver = chrome(tmp_path / "profile", size=(1280, 900))
    first, second = sorted(truth)
    try:
        wait = WebDriverWait(driver, 20, poll_frequency=0.05)
        driver.get(server.url)
        wait.until(lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-frame")
                   == str(first))
        assert driver.execute_script("return document.getElementById('frame').naturalWidth") \
            or wait.until(lambda d: d.execute_script(
                "return document.getElementById('frame').naturalWidth") > 0)
        driver.find_element(By.ID, "all-not").click()
        wait.until(lambda d: "saved frame" in d.find_element(By.ID, "saved").text)
        for cid in sorted(truth[first]):
            driver.find_element(By.CSS_SELECTOR, f"input[name='{cid}'][value='installed']").click()
            wait.until(lambda d, c=cid: json.loads(labels_path.read_text())["frames"][
                str(first)].get(c) == "installed")
        driver.find_element(By.CSS_SELECTOR, "input[name='stud_9'][value='unclear']").click()
        wait.until(lambda d: json.loads(labels_path.read_text())["frames"][str(first)].get(
            "stud_9") == "unclear")
        driver.find_element(By.ID, "next").click()
        wait.until(lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-frame")
                   == str(second))
        driver.find_element(By.ID, "copy").click()
        wait.until(lambda d: str(second) in json.loads(labels_path.read_text())["frames"])
        row = driver.find_element(By.CSS_SELECTOR, "tr[data-component='stud_1']")
        assert row.get_attribute("class") == "installed"
    finally:
        driver.quit()
        server.stop()
    saved = json.loads(labels_path.read_text())
    marks = saved["frames"][str(first)]
    assert {c for c, v in marks.items() if v == "installed"} == truth[first]
    assert marks["stud_9"] == "unclear" and marks["top_plate_layer_1"] == "not_installed"
    assert saved["frames"][str(second)] == marks
    assert saved["design"] == DESIGN.frame_id and saved["recording"] == "site.db3"
