"""Topic layout and the versioned JSON envelope every fleet message travels in."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

SCHEMA = "framewright.fleet/1"
#: what a cell publishes (the HTTP API's documents, wrapped) and what it reads
CELL_TOPICS = ("status", "state", "events", "plan", "metrics")
OFFERED = "designs/offered"
#: birth ("online", on connect) and death (the last will), retained, with the link's sequence
LINK = "link"


@dataclass(frozen=True)
class CellTopics:
    """The topics of one cell: ``<prefix>/<site>/<cell>/<name>``."""

    prefix: str
    site: str
    cell: str

    @property
    def root(self) -> str:
        """``<prefix>/<site>/<cell>``."""
        return f"{self.prefix}/{self.site}/{self.cell}"

    def of(self, name: str) -> str:
        """One topic of this cell."""
        return f"{self.root}/{name}"


def parse_topic(topic: str, prefix: str) -> tuple[str, str, str] | None:
    """(site, cell, name) of a cell topic under ``prefix``; None for anything else."""
    parts = topic.split("/")
    if len(parts) < 4 or parts[0] != prefix:
        return None
    return parts[1], parts[2], "/".join(parts[3:])


def envelope(kind: str, site: str, cell: str, data: Any, msg_id: str | None = None,
             seq: int | None = None, created: float | None = None) -> dict[str, Any]:
    """The document a cell publishes: schema version, who, when, a de-duplication id, data."""
    doc: dict[str, Any] = {"schema": SCHEMA, "kind": kind, "site": site, "cell": cell,
                           "created": round(created if created is not None else time.time(), 3),
                           "data": data}
    if msg_id is not None:
        doc["msg_id"], doc["seq"] = msg_id, seq
    return doc


def decode(payload: bytes) -> dict[str, Any] | None:
    """A fleet envelope from an MQTT payload; None when it is not one of ours."""
    try:
        doc = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA or "kind" not in doc:
        return None
    return doc
