"""Exit 1 (naming them) when pyproject.toml requires packages the lock file does not pin.

usage: python image-build/lock-check.py LOCK EXTRA...   (run with the build venv's python)
The requirements come from pyproject.toml (Python 3.11+), else the installed package's metadata.
"""

from __future__ import annotations

import re
import sys
from importlib.metadata import requires

from packaging.requirements import Requirement


def norm(name: str) -> str:
    """PEP 503 name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirements(extras: list[str]) -> list[str]:
    try:
        import tomllib
    except ImportError:  # Python 3.10 (the Jetson): the metadata of the installed package
        out = []
        for line in requires("framewright") or []:
            req = Requirement(line)
            if req.marker is None or any(req.marker.evaluate({"extra": e}) for e in extras):
                out.append(line)
        return out
    with open("pyproject.toml", "rb") as fh:
        project = tomllib.load(fh)["project"]
    optional = project.get("optional-dependencies", {})
    return list(project["dependencies"]) + [r for e in extras for r in optional.get(e, [])]


def main(argv: list[str]) -> int:
    """Compare the lock with what the package asks for."""
    lock, extras = argv[0], argv[1:]
    pinned = {norm(m.group(1)) for m in re.finditer(r"^([A-Za-z0-9_.-]+)==", open(lock).read(),
                                                    re.M)}
    wanted = {norm(Requirement(line).name) for line in _requirements(extras)}
    missing = sorted(wanted - pinned)
    if missing:
        print(f"{lock}: does not pin {', '.join(missing)} (run make lock and commit it)")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
