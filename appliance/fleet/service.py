"""The fleet link inside `framewright run`: started after the loop, never in its way."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from appliance.errors import FramewrightError
from appliance.fleet.cell import CellLink, OfferHandler
from appliance.fleet.reporter import CellSource
from appliance.fleet.settings import FleetSettings, site_id

log = logging.getLogger(__name__)


class LinkDown:
    """Stands in for a fleet link that could not start (shown on /health, never fatal)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason

    def health(self) -> dict[str, Any]:
        """Why there is no link."""
        return {"enabled": True, "connected": False, "last_error": self.reason, "queued": 0}

    def counters(self) -> dict[str, int]:
        """No traffic."""
        return {}

    def stop(self) -> None:
        """Nothing to stop."""


def resolve_tls(settings: FleetSettings, base: Path) -> None:
    """Relative certificate paths in site.yaml resolve against the config file's folder."""
    tls = settings.broker.tls
    for name in ("ca_file", "cert_file", "key_file"):
        value = getattr(tls, name)
        if not value.is_absolute():
            setattr(tls, name, base / value)


def loop_source(loop: Any) -> CellSource:
    """The loop's documents, as the HTTP API serves them."""

    def state() -> dict[str, Any] | None:
        with loop.lock:
            return dict(loop.state) if loop.state is not None else None

    def plan() -> dict[str, Any]:
        with loop.lock:
            return {"cycle": loop.cycle_no, "plan": loop.plan_json,
                    "frontier": list(loop.frontier), "robots": dict(loop.robots)}

    def metrics() -> dict[str, Any]:
        timer = loop.timer
        return {"cycles": loop.cycle_no, "installed": len(loop.installed),
                "counters": dict(loop.counters),
                "stage_last_s": {k: round(v, 4) for k, v in timer.last_s.items()}}

    return CellSource(status=loop.status, state=state, plan=plan, metrics=metrics)


def start_cell_link(config: Any, base: Path, loop: Any, store_path: Path,
                    on_offer: OfferHandler | None = None) -> CellLink | LinkDown | None:
    """Start the configured fleet link (None when off); a link that cannot start is reported."""
    settings: FleetSettings = config.fleet
    if not settings.enabled:
        return None
    resolve_tls(settings, base)

    def on_event(kind: str, severity: str, message: str, data: dict[str, Any]) -> None:
        loop.event(kind, severity, message, data)

    try:
        link = CellLink(settings, site_id(settings.site, config.site_name), store_path,
                        loop_source(loop), on_offer, on_event)
        link.start()
    except FramewrightError as exc:
        log.error("fleet link not started: %s", exc)
        loop.event("fault", "degraded", f"fleet link not started: {exc}", {"part": "fleet"})
        return LinkDown(str(exc))
    log.info("fleet link to %s:%d as %s", settings.broker.host, settings.broker.port,
             link.topics.root)
    return link
