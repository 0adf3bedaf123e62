"""`make fault-matrix`: every cell of faults x phases x robot kinds, plus the person cells,
each as real processes (tests/faultmatrix/cell.py), `--jobs` cells side by side.

Prints one line per cell and ends with `fault matrix: N cells, M unsafe` (M: cells whose
oracle failed; a cell that could not run counts as unsafe: nothing is assumed safe). Exit 1
when M > 0. `--bench FILE` writes the figures (partner halt, person-to-stop) as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from tests.faultmatrix.cell import FAULTS, PHASES, REPO

KINDS = ("canopen", "ur")


def cells(kinds: tuple[str, ...] = KINDS) -> list[tuple[str, str, str, str]]:
    """Faults x phases x kinds (no person), then the person cells at a co-lift."""
    out = [(k, f, p, "absent") for k in kinds for f in FAULTS for p in PHASES]
    out += [(k, "none", "co_lifting", person) for k in kinds for person in ("absent", "entering", "inside")]
    return out


def run_one(cell: tuple[str, str, str, str], timeout_s: float) -> dict:
    cmd = [sys.executable, "-m", "tests.faultmatrix.cell", *cell]
    try:
        done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout_s,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
        line = next((ln for ln in reversed(done.stdout.splitlines()) if ln.startswith("{")), None)
        if line is None:
            return {"cell": list(cell), "unsafe": [], "error": f"no result (rc {done.returncode}): "
                    f"{done.stderr.strip().splitlines()[-1:] or ''}"}
        return json.loads(line)
    except subprocess.TimeoutExpired:
        return {"cell": list(cell), "unsafe": [], "error": f"timed out after {timeout_s:g} s"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--only", default="", help="substring a cell's name must contain")
    parser.add_argument("--timeout", type=float, default=90.0, help="seconds per cell")
    parser.add_argument("--bench", type=Path, default=None, help="write the figures here (JSON)")
    args = parser.parse_args(argv)
    todo = [c for c in cells(tuple(args.kinds.split(","))) if args.only in " ".join(c)]
    t0 = time.monotonic()
    unsafe = 0
    results = []
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        def attempt(cell: tuple[str, str, str, str]) -> dict:
            result = run_one(cell, args.timeout)
            if result.get("error") and not result.get("unsafe"):  # could not set up: once more
                result = run_one(cell, args.timeout)
                result["retried"] = True
            return result

        for result in pool.map(attempt, todo):
            results.append(result)
            bad = result.get("unsafe") or ([result["error"]] if result.get("error") else [])
            unsafe += bool(bad)
            name = " ".join(result["cell"])
            figures = " ".join(f"{k}={v}" for k, v in (result.get("figures") or {}).items())
            print(f"{'UNSAFE' if bad else 'safe  '} {name:<46} {figures}"
                  + (f"  {'; '.join(bad)}" if bad else ""), flush=True)
    if args.bench is not None:
        args.bench.write_text(json.dumps(results, indent=1))
    print(f"({time.monotonic() - t0:.0f} s, {args.jobs} side by side)")
    print(f"fault matrix: {len(results)} cells, {unsafe} unsafe")
    return 1 if unsafe else 0


if __name__ == "__main__":
    raise SystemExit(main())
