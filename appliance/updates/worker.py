"""Import a staged design in a separate process under size, entity, time and memory limits.

`python -m appliance.updates.worker SUFFIX MAX_COMPONENTS SETTINGS MEMORY_MB CPU_S` reads the design
file on stdin and writes the SCM as JSON on stdout, or one line on stderr and exit 2.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from appliance.updates.errors import BundleRefused
from appliance.updates.settings import ImportLimits

#: how one "entity" is recognised per format, counted before the real parser runs
_ENTITY = {".dxf": re.compile(rb"\n\s*0\r?\n"), ".ifc": re.compile(rb"\n#\d+\s*="),
           ".btlx": re.compile(rb"<"), ".json": re.compile(rb"\"component_id\"")}


def count_entities(data: bytes, suffix: str) -> int:
    """A cheap count of records in the file, so that a huge drawing is refused unparsed."""
    pattern = _ENTITY.get(suffix)
    return len(pattern.findall(data)) if pattern is not None else 0


def _limit(memory_mb: int, cpu_s: float) -> None:
    """Cap this process's address space and CPU time (called first thing in the worker)."""
    import resource

    size = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (size, size))
    cpu = int(cpu_s) + 1
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))


def import_limited(data: bytes, suffix: str, name: str, limits: ImportLimits,
                   design_settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """The design's SCM as JSON data, imported in a worker; raises BundleRefused('import')."""
    if len(data) > limits.max_bytes:
        raise BundleRefused(name, "too_large", f"design file {len(data)} bytes, at most "
                                               f"{limits.max_bytes}")
    entities = count_entities(data, suffix)
    if entities > limits.max_entities:
        raise BundleRefused(name, "import", f"{entities} entities, at most {limits.max_entities}")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    args = [sys.executable, "-m", "appliance.updates.worker", suffix, str(limits.max_components),
            json.dumps(design_settings or {}), str(limits.memory_mb), str(limits.timeout_s)]
    try:
        proc = subprocess.run(args, input=data, capture_output=True, timeout=limits.timeout_s,
                              env=env, cwd=str(Path(__file__).resolve().parents[2]))
    except subprocess.TimeoutExpired:
        raise BundleRefused(name, "import", f"import took longer than {limits.timeout_s:g} s"
                            ) from None
    if proc.returncode != 0:
        lines = proc.stderr.decode(errors="replace").strip().splitlines()
        if proc.returncode < 0 or not lines:
            why = f"the import worker died (signal {-proc.returncode})" if proc.returncode < 0 \
                else f"the import worker failed (exit {proc.returncode})"
        elif "MemoryError" in lines[-1]:
            why = f"the import needs more than {limits.memory_mb} MB"
        else:
            why = lines[-1]
        raise BundleRefused(name, "import", why)
    try:
        return dict(json.loads(proc.stdout))
    except (json.JSONDecodeError, TypeError, ValueError):
        raise BundleRefused(name, "import", "the import worker wrote no design") from None


def main(argv: list[str]) -> int:
    """Worker entry point (stdin: file bytes)."""
    suffix, max_components, settings_json = argv[0], int(argv[1]), argv[2]
    _limit(int(argv[3]), float(argv[4]))
    from appliance.errors import BadInputError

    data = sys.stdin.buffer.read()
    with tempfile.TemporaryDirectory(prefix="fw-import-") as tmp:
        path = Path(tmp) / f"design{suffix}"
        path.write_bytes(data)
        try:
            if suffix == ".json":
                from appliance.design.model import load_design

                design = load_design(path)
            else:
                from appliance.design.importer import import_design
                from appliance.design.settings import DesignSettings

                design = import_design(path, DesignSettings(**json.loads(settings_json)))
        except BadInputError as exc:
            print(exc.problem.replace("\n", " "), file=sys.stderr)
            return 2
    if len(design.components) > max_components:
        print(f"{len(design.components)} components, at most {max_components}", file=sys.stderr)
        return 2
    out = design.model_dump(mode="json")
    out.pop("source_file", None)
    sys.stdout.write(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
