"""Field-update benchmark: verifying a signed bundle, importing a staged design in the limited
worker, and a crew login round trip under the lock-out bookkeeping.

`python -m tests.bench.bench_updates`; the designs are the reference wall (DXF) and its
components.json, signed in code with a fresh key.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _median(fn, n: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    """Print the figures."""
    import json

    from appliance.service.auth import Authenticator
    from appliance.updates.bundle import Target, pack, verify
    from appliance.updates.keys import TrustStore, keygen, load_private
    from appliance.updates.settings import ImportLimits
    from appliance.updates.worker import import_limited
    from tests.fixtures.reference_frame import provisional_design

    with tempfile.TemporaryDirectory() as tmp:
        key_path, pub, _ = keygen(Path(tmp))
        key, trust = load_private(key_path), TrustStore.load(pub)
        big = pack(key, "package", "2.0", Target(site="s"),
                   [("framewright_2.0_all.deb", "package", os.urandom(50 * 1024 * 1024))])
        s = _median(lambda: verify(big, trust, site="s"), 5)
        print(f"bundle_verify_50MB: {s:.3f} s (target 1 s)")
        small = pack(key, "design", "2", Target(site="s"), [("w.json", "design", b"x" * 100_000)])
        ms = 1000 * _median(lambda: verify(small, trust, site="s"), 50)
        print(f"bundle_verify_100kB: {ms:.2f} ms (target 20 ms)")
    limits = ImportLimits()
    dxf = (REPO / "configs/designs/reference-frame.dxf").read_bytes()
    scm = json.dumps(provisional_design().model_dump(mode="json")).encode()
    print(f"worker_import_dxf: {_median(lambda: import_limited(dxf, '.dxf', 'w', limits), 3):.2f}"
          " s (target 5 s)")
    print(f"worker_import_json: {_median(lambda: import_limited(scm, '.json', 'w', limits), 3):.2f}"
          " s (target 2 s)")
    auth = Authenticator("t" * 32, "583920", max_failures=5, global_failures=50)
    n = 10_000
    t0 = time.perf_counter()
    for i in range(n):
        auth.check(f"10.0.{i % 250}.{i // 250 % 250}", pin=f"{i:06d}")
    print(f"auth_check_failed_pin: {1e6 * (time.perf_counter() - t0) / n:.1f} us (target 100 us)")


if __name__ == "__main__":
    from tests.bench.run_all import pin_one_core

    pin_one_core()
    main()
