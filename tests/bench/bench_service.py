"""Service benchmark: closed-loop cycle time (geometric back-end, sim camera) and resident memory.

Runs the real stages in-process as `framewright run` does (no HTTP clients), 20 cycles with the
simulated crew, then reads the process's resident set from /proc.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def make_loop(folder: str) -> Any:
    """The real stages of the default site.yaml in-process, as `framewright run` builds them,
    with the store in ``folder``."""
    from appliance.config import load_config
    from appliance.service.led import VirtualLed
    from appliance.service.loop import ServiceLoop
    from appliance.service.runner import bind_world, design_in_force
    from appliance.service.wiring import build_services
    from appliance.state.store import Store

    config, base = load_config()
    config.service.usb.enabled = False
    store = Store(Path(folder) / "bench.db")
    version, design = design_in_force(store, config)
    loop = ServiceLoop(config.service, store, build_services(config, design, base), version,
                       VirtualLed())
    bind_world(loop)
    return loop


def main(cycles: int = 20) -> None:
    """Print the service's figures."""
    with tempfile.TemporaryDirectory() as tmp:
        loop = make_loop(tmp)
        loop.cycle()  # warm-up: first frame, first agent run, first plan
        times, own = [], []
        for _ in range(cycles):
            t0 = time.perf_counter()
            loop.cycle()
            times.append(time.perf_counter() - t0)
            own.append(times[-1] - loop.timer.last_s.get("camera", 0.0))
        timer = loop.timer
        agent_runs = loop.counters["agent_runs"]
        loop.shutdown()
    own.sort()
    median = 1000 * statistics.median(own)
    p95 = 1000 * own[int(0.95 * (len(own) - 1))]
    print(f"service loop cycle, geometric back-end (median, excl. rendering the sim frame): "
          f"{median:.0f} ms (target < 500 ms: the default 2 Hz on one core)")
    print(f"service loop cycle, geometric back-end (p95, excl. rendering): {p95:.0f} ms "
          f"(target < 500 ms)")
    print(f"service loop cycle incl. the simulator rendering the frame (median): "
          f"{1000 * statistics.median(times):.0f} ms (target: informational)")
    for stage in ("perception", "agents", "event", "plan", "execute"):
        if timer.count[stage]:
            avg = 1000 * timer.total_s[stage] / timer.count[stage]
            print(f"service stage {stage} (mean over {timer.count[stage]} runs): {avg:.1f} ms "
                  "(target: informational)")
    print(f"service agent chain runs: {agent_runs} of {cycles + 1} cycles "
          "(target: only when the evidence changed)")
    print(f"service resident memory: {_rss_mb():.0f} MB (target < 400 MB without a VLM loaded)")


if __name__ == "__main__":
    main()
