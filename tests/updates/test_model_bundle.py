"""A signed `model` bundle: verified, staged (nothing loadable yet), accepted by the crew, put
in the models folder with its projector, listed by `models verify`, and loaded by the box's
own llama_cpp back-end; a staged file changed before the accept is never put in place."""

from __future__ import annotations

import json

import pytest

from appliance.agents.llama_cpp import LlamaCppBackend, library_status
from appliance.agents.settings import LlamaCppSettings
from appliance.updates.bundle import Target, pack
from appliance.updates.errors import BundleRefused
from appliance.updates.keys import keygen, load_private
from tests.agents.helpers import inputs, tiny_design
from tests.updates.conftest import SITE
from tests.updates.test_staging import Box

gguf = pytest.importorskip("gguf")

from tests.agents.tinyvlm import write_pair  # noqa: E402


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    return write_pair(tmp_path_factory.mktemp("made-in-the-office"))


@pytest.fixture
def box(tmp_path, office, monkeypatch):
    models = tmp_path / "var-lib-framewright-models"
    manifest = tmp_path / "manifest.yaml"
    manifest.write_text(f"search_dirs: [{models}]\nmodels: {{}}\n")
    monkeypatch.setenv("FRAMEWRIGHT_MODELS", str(manifest))
    return Box(tmp_path, office, models_dir=models)


@pytest.fixture(scope="module")
def model_key(office, tmp_path_factory):
    """The office's key for the `model` role, trusted by the box for that role only."""
    key, pub, kid = keygen(tmp_path_factory.mktemp("model-key"), "model")
    (office.keys_dir / f"model-{kid}.pub").write_bytes(pub.read_bytes())
    return key


def _bundle(key, pair, version="1", files=None, note="tiny random VLM") -> bytes:
    files = files or [(p.name, "model", p.read_bytes()) for p in pair]
    return pack(load_private(key), "model", version, Target(site=SITE), files, note=note)


def test_a_model_bundle_is_staged_accepted_listed_and_loaded(box, model_key, pair, capsys):
    from appliance.cli import main

    backend = LlamaCppBackend(LlamaCppSettings(model="tiny-vlm", n_ctx=12288, n_threads=1,
                                               max_tokens=400))
    ok, why = backend.available()
    assert not ok and "unknown model 'tiny-vlm'" in why
    staged = box.updates.receive(_bundle(model_key, pair), "usb:tiny-vlm.fwb")
    assert staged.entry.kind == "model" and staged.entry.status == "pending"
    assert not backend.available()[0]  # staged is not loadable
    box.updates.accept(staged.entry.id, "session:phone")
    active = box.updates.safe_point(idle=False)
    assert active is not None and active.status == "active" and active.kind == "model"
    assert any("model tiny-vlm version 1" in e[2] for e in box.events)
    assert main(["models", "verify", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["tiny-vlm"]["kind"] == "vision" and rows["tiny-vlm"]["status"] == "ok"
    assert rows["tiny-vlm-mmproj"]["kind"] == "projector"
    assert rows["tiny-vlm"]["found"] == "search dir"
    if not library_status()[0]:
        pytest.skip(library_status()[1])
    assert backend.available() == (True, "") and backend.vision
    try:
        raw = backend.filter(inputs(tiny_design(), images=False))
    finally:
        backend.close()
    assert json.loads(raw).keys() == {"filtered_rectangles"}
    # an older or equal version is refused (anti-rollback, as for designs)
    with pytest.raises(BundleRefused, match="not newer"):
        box.updates.receive(_bundle(model_key, pair, "1", note="another"), "usb:other.fwb")


def test_a_model_changed_after_staging_is_never_put_in_place(box, model_key, pair):
    staged = box.updates.receive(_bundle(model_key, pair, "2"), "usb:tiny.fwb")
    held = next(box.updates.settings.models_dir.glob(".staged/*/tiny-vlm.gguf"))
    held.write_bytes(held.read_bytes()[:-10] + b"0123456789")
    box.updates.accept(staged.entry.id, "pin")
    assert box.updates.safe_point(idle=False) is None
    assert box.updates.ledger.get(staged.entry.id).status == "pending"
    assert not (box.updates.settings.models_dir / "tiny-vlm.gguf").exists()
    assert any("could not be put in place" in e[2] and "sha256" in e[2] for e in box.events)


def test_a_model_bundle_holds_gguf_files_only(office, model_key, pair):
    files = [(pair[0].name, "model", pair[0].read_bytes()), ("notes.txt", "model", b"hello")]
    with pytest.raises(ValueError, match="a model bundle holds a .gguf model"):
        _bundle(model_key, pair, "3", files)
    with pytest.raises(ValueError, match="a model bundle holds"):
        pack(load_private(office.key_path), "design", "3", Target(site=SITE),
             [("wall.json", "design", b"{}"), (pair[0].name, "model", b"GGUF")])


def test_bundle_create_packs_a_model_and_its_projector(box, model_key, pair, tmp_path, capsys):
    from appliance.cli import main

    out = tmp_path / "tiny-vlm.fwb"
    assert main(["bundle", "create", "--key", str(model_key), "--model", str(pair[0]),
                 "--model", str(pair[1]), "--version", "4", "--site", SITE,
                 "--out", str(out)]) == 0
    assert "model version 4" in capsys.readouterr().out
    staged = box.updates.receive(out, "usb:tiny-vlm.fwb")
    assert staged.entry.kind == "model" and staged.entry.status == "pending"
    assert main(["bundle", "create", "--key", str(model_key), "--model", str(pair[0]),
                 "--config", str(pair[1]), "--version", "5", "--site", SITE,
                 "--out", str(out)]) == 2
    assert "nothing else" in capsys.readouterr().err
