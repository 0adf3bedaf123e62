"""VLM back-end figures: prompt building, loopback round trip, dead-link cost, local model."""

from __future__ import annotations

import logging
import statistics
import time

import numpy as np

from appliance.agents.base import AgentChain, AgentInputs
from appliance.agents.openai import OpenAIBackend
from appliance.agents.prompting import match_messages
from appliance.agents.scripted import ScriptedBackend
from appliance.agents.settings import LlamaCppSettings, OpenAISettings
from appliance.agents.vlm_server import VLMServer
from tests.agents.helpers import frame, rectangles_for
from tests.fixtures.reference_frame import provisional_design


def _inputs() -> AgentInputs:
    design = provisional_design()
    installed = design.ids()[:20]
    img = np.random.default_rng(0).integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    return AgentInputs(design=design, perception=rectangles_for(design, installed),
                       frame=frame(installed, size=(720, 1280)), design_image=img,
                       perception_image=img)


def _p50_ms(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1000)
    return statistics.median(times)


def main() -> None:
    logging.disable(logging.WARNING)  # the chain logs every fallback; figures only here
    inp = _inputs()
    ms = _p50_ms(lambda: match_messages(inp, vision=False), 50)
    print(f"match prompt, text form (27 components): {ms:.2f} ms p50 (target < 5)")
    ms = _p50_ms(lambda: match_messages(inp, vision=True), 5)
    print(f"match prompt, vision form (2 PNG data URLs, 1280x720 noise): {ms:.0f} ms p50 "
          f"(target < 300)")
    with VLMServer() as srv:
        b = OpenAIBackend(OpenAISettings(base_url=srv.base_url, model="scripted"))
        chain = AgentChain([b])
        ms = _p50_ms(lambda: chain.match(inp), 10)
        print(f"openai back-end round trip on loopback (vision, validated): {ms:.0f} ms p50 "
              f"(target < 400)")
        b.close()
    with VLMServer(default="hang") as srv:
        b = OpenAIBackend(OpenAISettings(base_url=srv.base_url, model="scripted", timeout_s=0.2,
                                         breaker_failures=1))
        chain = AgentChain([b, ScriptedBackend()])
        t = time.perf_counter()
        for _ in range(20):
            chain.filter(inp)
        total = time.perf_counter() - t
        print(f"hung server, 20 frames, timeout 0.2 s, breaker 1: {total:.2f} s total, "
              f"{len(srv.requests)} request(s) (target: one timeout, ~0.2 s)")
        b.close()
    _bench_llama(inp)


def _bench_llama(inp: AgentInputs) -> None:
    from appliance.agents.llama_cpp import LlamaCppBackend

    llama = LlamaCppBackend(LlamaCppSettings(model="gemma3-270m-q4-k-m", n_ctx=4096,
                                             max_tokens=32, n_threads=1))
    ok, why = llama.available()
    if not ok:
        print(f"llama_cpp filter call: not run ({why})")
        return
    design = inp.design
    small = AgentInputs(design=design, perception=rectangles_for(design, design.ids()[:5]),
                        frame=inp.frame)
    t = time.perf_counter()
    llama.filter(small)
    ms = (time.perf_counter() - t) * 1000
    tokens = llama.stats["prompt_tokens"]
    print(f"llama_cpp filter call (5 rectangles), gemma3-270m text-only, 1 thread: {ms:.0f} ms for {tokens} "
          f"prompt tokens, load {llama.stats['load_ms']} ms (target: informative)")
    llama.close()
