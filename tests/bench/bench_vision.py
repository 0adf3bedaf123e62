"""The vision path's cost on one core: the tiny random-weight VLM pair (tests/agents/tinyvlm.py)
through the box's llama_cpp back-end. Image tokens per frame, seconds per call, and the split
between the images and the text; an Orin-class estimate follows from these with stated rates.

The tiny pair has a 64-wide, 2-layer text model and CLIP encoder: its seconds are the floor of
the path (image decode, CLIP, prompt, grammar), not a real VLM's cost.
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

from appliance.agents.llama_cpp import LlamaCppBackend
from appliance.agents.models import ModelManifest, sha256_file
from appliance.agents.prompting import filter_messages, filter_schema
from appliance.agents.settings import LlamaCppSettings
from tests.agents.helpers import inputs
from tests.agents.tinyvlm import TinyVLM, write_pair
from tests.fixtures.reference_frame import provisional_design


def _text_only(messages: list[dict]) -> list[dict]:
    out = []
    for m in messages:
        content = m["content"]
        if isinstance(content, list):
            content = [p for p in content if p["type"] == "text"]
        out.append({**m, "content": content})
    return out


def main() -> None:
    logging.disable(logging.WARNING)
    size = TinyVLM()
    with tempfile.TemporaryDirectory() as tmp:
        model, proj = write_pair(Path(tmp))
        manifest = ModelManifest.model_validate({"search_dirs": [tmp], "models": {
            "tiny": {"file": model.name, "sha256": sha256_file(model), "mmproj": "proj"},
            "proj": {"file": proj.name, "sha256": sha256_file(proj)}}})
        b = LlamaCppBackend(LlamaCppSettings(model="tiny", n_ctx=16384, n_threads=1,
                                             max_tokens=400), manifest=manifest)
        design = provisional_design()
        inp = inputs(design, installed=design.ids()[:20], images=False)
        msgs = filter_messages(inp, vision=True)
        schema = filter_schema(inp)
        b.load()
        runs = []
        for messages in (msgs, _text_only(msgs), msgs, _text_only(msgs)):
            before = b.stats["prompt_tokens"]
            t = time.perf_counter()
            b.complete(messages, schema)
            runs.append((time.perf_counter() - t, b.stats["prompt_tokens"] - before))
        b.close()
    (v_s, v_tok), (t_s, t_tok) = runs[2], runs[3]  # warm runs
    per_frame = v_tok - t_tok
    print(f"tiny VLM pair: {(model_size := size.image_tokens)} image tokens per image "
          f"({size.image_size} px, {size.patch} px patches); the Filter call sends 2 images")
    print(f"image tokens per frame (Filter: perception image + scene photo): {per_frame} "
          f"measured from the prompt token counts (projector: {2 * model_size})")
    print(f"vision Filter call, 1 thread: {v_s:.2f} s ({v_tok} prompt tokens); the same text "
          f"without images: {t_s:.2f} s; so the images cost {v_s - t_s:.2f} s on this floor")
