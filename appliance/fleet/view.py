"""`framewright fleet`: the office's page of every cell, fed by a subscription to the broker."""

from __future__ import annotations

import json
import signal
import threading
from pathlib import Path
from typing import Any

from appliance.fleet.board import Board
from appliance.fleet.link import MqttLink
from appliance.fleet.settings import FleetViewSettings

STATIC = Path(__file__).resolve().parent / "static"
PAGES = {"index.html": "text/html", "fleet.js": "text/javascript", "fleet.css": "text/css"}


def create_fleet_app(board: Board, link: MqttLink | None = None) -> Any:
    """The fleet page's HTTP app: the page, its assets, ``/cells`` and ``/health``."""
    from fastapi import FastAPI, HTTPException, Query
    from fastapi.responses import FileResponse, Response

    app = FastAPI(title="Framewright fleet", docs_url=None, redoc_url=None, openapi_url=None)

    @app.get("/")
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/static/{name}")
    def static(name: str) -> FileResponse:
        if name not in PAGES:
            raise HTTPException(404, "no such file")
        return FileResponse(STATIC / name, media_type=PAGES[name])

    @app.get("/cells")
    def cells(offset: int = Query(0, ge=0), limit: int = Query(100, ge=1, le=500),
              site: str | None = Query(None, max_length=64),
              events: int = Query(5, ge=0, le=1000)) -> Response:
        total, page = board.page(offset, limit, site, events)
        body = {"cells": page, "total": total, "offset": offset, "limit": limit,
                "broker_connected": link is not None and link.connected.is_set()}
        # plain json.dumps: FastAPI's own encoder walks every value in Python (slow at scale)
        return Response(json.dumps(body, separators=(",", ":"), default=str),
                        media_type="application/json")

    @app.get("/cells/{site}/{cell}/events")
    def events(site: str, cell: str, after: int = Query(0, ge=0),
               limit: int = Query(1000, ge=1, le=10_000)) -> dict[str, Any]:
        if (site, cell) not in board.cells:
            raise HTTPException(404, "no such cell")
        return {"events": board.history.events(site, cell, after, limit)}

    @app.get("/health")
    def health() -> dict[str, Any]:
        state = link.health() if link is not None else {"connected": False, "last_error": "",
                                                        "callback_errors": 0}
        connected = bool(state["connected"])
        return {"status": "ok" if connected else "degraded",
                "broker_connected": connected, **state, "cells": len(board.cells),
                "malformed": board.malformed, "duplicates": board.duplicates,
                "events": board.events_taken,
                "ignored": board.ignored}

    return app


def subscribe(settings: FleetViewSettings, board: Board) -> MqttLink:
    """The office's subscription to every cell's topics."""
    prefix = settings.broker.topic_prefix
    link = MqttLink(settings.broker, settings.client_id, (f"{prefix}/+/+/#",), board.on_message,
                    session_expiry_s=settings.session_expiry_s, commit=board.commit)
    link.start()
    return link


def run_fleet_view(settings: FleetViewSettings, say: Any = print) -> int:
    """Serve the fleet page until SIGTERM/SIGINT."""
    from appliance.service.runner import start_http

    board = Board(settings.broker.topic_prefix, settings.events_kept, settings.offline_after_s,
                  settings.history_file, settings.history_kept, autocommit=False)
    link = subscribe(settings, board)
    http = start_http(create_fleet_app(board, link), settings.host, settings.port)
    say(f"fleet page: {http.url}")
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        stop.wait()
    finally:
        http.stop()
        link.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0
