"""`make bench`: run every tests/bench/bench_*.py on one core and print their figures.

Each benchmark module defines `main() -> None` that prints `name: value unit (target ...)`
lines. Pinning to one core and one thread mirrors the targets ("on one core").
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import time
from pathlib import Path


def pin_one_core() -> None:
    """Run on a single CPU with single-threaded numeric libraries."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass


def run_one(name: str) -> int:
    """Run one benchmark module in this process (pinned to one core), with its defaults.

    The module sees a command line of its own name only: a benchmark that parses
    ``sys.argv`` must not read run_all's ``--one NAME``.
    """
    pin_one_core()
    sys.argv = [f"tests.bench.{name}"]
    importlib.import_module(f"tests.bench.{name}").main()
    return 0


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "--one":
        return run_one(argv[1])
    here = Path(__file__).resolve().parent
    names = sorted(p.stem for p in here.glob("bench_*.py"))
    if argv:
        names = [n for n in names if any(a in n for a in argv)]
    failed = 0
    for name in names:
        print(f"== {name}", flush=True)
        start = time.perf_counter()
        # each benchmark in its own process: memory figures and caches stay its own
        rc = subprocess.call([sys.executable, "-m", "tests.bench.run_all", "--one", name])
        if rc:  # a broken benchmark must not hide the others' figures
            print(f"   {name} failed (exit {rc})", flush=True)
            failed += 1
        print(f"   ({time.perf_counter() - start:.1f} s)", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
