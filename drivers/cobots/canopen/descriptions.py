"""Device descriptions (EDS/DCF) as vendors ship them, made readable for `canopen` where they need it.

Real files carry quirks canopen's importer stops on: a DOMAIN object (ObjectType 0x2) given with
no DataType or AccessType (maxon's EPOS EDSs have one, a data recorder buffer). Such objects are no
part of what the box uses; a copy without them is written to a cache and its repairs listed, so
nothing is changed silently. Anything else that does not parse is one line naming the file.
"""

from __future__ import annotations

import configparser
import hashlib
import re
import tempfile
from pathlib import Path

import canopen

_SECTION = re.compile(r"\[([0-9A-Fa-f]{4}(?:sub[0-9A-Fa-f]+)?)\]")


class DescriptionError(ValueError):
    """A device description that cannot be read (one line: the file and why)."""


def repaired(text: str) -> tuple[str, list[str]]:
    """The description without DOMAIN objects that lack a data type, and the objects dropped."""
    kept, dropped = [], []
    for section in re.split(r"(?m)^(?=\[)", text):
        head = _SECTION.match(section)
        if head and re.search(r"(?mi)^ObjectType=0x0*2\s*$", section) and not re.search(r"(?mi)^DataType=", section):
            dropped.append(head.group(1))
            continue
        kept.append(section)
    return "".join(kept), dropped


def readable(path: Path) -> tuple[Path, list[str]]:
    """A path canopen can import for this description (the file itself, or a repaired copy) and the repairs."""
    if not path.is_file():
        raise DescriptionError(f"{path}: no such device description")
    try:
        canopen.import_od(str(path))
        return path, []
    except (configparser.Error, KeyError, ValueError) as first:
        text = path.read_text(encoding="latin-1")
        fixed, dropped = repaired(text)
        if not dropped:
            raise DescriptionError(f"{path}: does not parse: {first}") from None
        cache = Path(tempfile.gettempdir()) / "framewright-eds"
        cache.mkdir(exist_ok=True)
        copy = cache / f"{path.stem}-{hashlib.sha256(text.encode('latin-1')).hexdigest()[:12]}{path.suffix}"
        copy.write_text(fixed, encoding="latin-1")
        try:
            canopen.import_od(str(copy))
        except (configparser.Error, KeyError, ValueError) as exc:
            raise DescriptionError(f"{path}: does not parse: {exc}") from None
        return copy, [f"dropped DOMAIN object {o}h without a data type" for o in dropped]
