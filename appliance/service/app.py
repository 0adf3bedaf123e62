"""The crew's HTTP interface: read endpoints, SSE, images, metrics, authenticated writes."""

from __future__ import annotations

import asyncio
import ipaddress
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from fastapi import APIRouter, Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import (
    FileResponse,
    JSONResponse,
    PlainTextResponse,
    Response,
)
from pydantic import BaseModel, ConfigDict, Field
from sse_starlette import EventSourceResponse, ServerSentEvent

from appliance import __version__
from appliance.errors import BadInputError
from appliance.service.auth import Authenticator, OriginCheck
from appliance.service.hub import SSE_SEP, sse_event, stored_event
from appliance.service.images import png_bytes, render_state
from appliance.service.limits import BodyLimit
from appliance.service.loop import ServiceLoop
from appliance.service.metrics import prometheus_text
from appliance.state.store import ReplayError, StoreError

STATIC = Path(__file__).resolve().parent / "static"
STATIC_FILES = {"app.js": "text/javascript", "updates.js": "text/javascript",
                "style.css": "text/css"}
SESSION_COOKIE = "fw_session"
#: the stable prefix of the API; the unprefixed paths of version 0.1 keep working
API_PREFIX = "/v1"
#: stored events a reconnecting browser is sent at most
REPLAY_LIMIT = 500
#: a comment line this often keeps an idle event stream open through proxies
KEEPALIVE_S = 15
#: where /docs loads Swagger UI's script and style from (the box's own copy)
DOCS_ASSETS = "/docs/assets"


@dataclass
class AppServices:
    """What the HTTP interface serves: the running loop and the authenticator."""

    loop: ServiceLoop
    auth: Authenticator
    updates: Any = None  # appliance.updates.staging.Updates, when field updates are on
    tls_fingerprint: str | None = None  # SHA-256 of the box's certificate when serving HTTPS
    tls_cert: Path | None = None  # that certificate, offered to phones to trust once


class HttpError(Exception):
    """An HTTP error with a clear one-line message."""

    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None) -> None:
        super().__init__(message)
        self.status, self.message, self.headers = status, message, headers or {}


class ConfirmRequest(BaseModel):
    """A crew member says a component is installed or removed."""

    model_config = ConfigDict(extra="forbid")

    component_id: str = Field(..., min_length=1, max_length=120)
    action: Literal["installed", "removed"]
    request_id: str = Field(..., pattern=r"^[A-Za-z0-9_.:-]{8,80}$",
                            description="unique per tap (a replayed id is refused)")


class AcknowledgeRequest(BaseModel):
    """A crew member acknowledges a stopped robot (its fault, a hold) or a held member."""

    model_config = ConfigDict(extra="forbid")

    target: str = Field(..., min_length=1, max_length=120,
                        description="the robot, or for lower_together / member_taken the member")
    action: str = Field(..., min_length=1, max_length=40,
                        description="reset_fault, enable, power_on, release_brakes, "
                        "unlock_protective_stop, home, resume, lower_together, member_taken")


class LoginRequest(BaseModel):
    """A phone logs in with the crew PIN and gets a session cookie."""

    model_config = ConfigDict(extra="forbid")

    pin: str = Field(..., min_length=1, max_length=32)


def _client(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host in ("localhost", "testclient")


def offline_docs(app: FastAPI) -> None:
    """Swagger UI at /docs from the box's own copy (swagger-ui-bundle): no CDN, works offline."""
    from fastapi.openapi.docs import get_swagger_ui_html
    from fastapi.staticfiles import StaticFiles
    from swagger_ui_bundle import swagger_ui_path

    app.mount(DOCS_ASSETS, StaticFiles(directory=str(swagger_ui_path)), name="swagger-ui")

    @app.get("/docs", include_in_schema=False)
    def docs() -> Response:
        return get_swagger_ui_html(
            openapi_url=str(app.openapi_url), title=f"{app.title} API",
            swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_ASSETS}/favicon-32x32.png")


def create_app(config: Any, services: AppServices) -> FastAPI:
    """The FastAPI application for one running service: the page, and the API under /v1 (also
    at the old unprefixed paths); OpenAPI at /v1/openapi.json, Swagger UI at /docs."""
    loop, auth = services.loop, services.auth
    http = loop.settings.http
    app = FastAPI(title="Framewright appliance", version=__version__,
                  description="Watches the assembly table, plans and drives the cobots. "
                  f"The API is under {API_PREFIX}/ (the unprefixed paths are kept).",
                  openapi_url=f"{API_PREFIX}/openapi.json", docs_url=None, redoc_url=None)
    if http.docs:
        offline_docs(app)
    app.add_middleware(OriginCheck)  # every write from the box's own page (or not a browser)
    app.add_middleware(BodyLimit, max_bytes=http.max_body_bytes)
    api = APIRouter()
    image_cache: dict[str, tuple[Any, bytes]] = {}

    @app.exception_handler(HttpError)
    async def _http_error(request: Request, exc: HttpError) -> JSONResponse:
        return JSONResponse({"error": exc.message}, status_code=exc.status, headers=exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        first = errors[0] if errors else {"loc": (), "msg": "invalid request"}
        where = ".".join(str(p) for p in first.get("loc", ()) if p != "body") or "body"
        return JSONResponse({"error": f"malformed request: {where}: {first.get('msg')}"},
                            status_code=422)

    def credentials(request: Request) -> tuple[str | None, str | None, str | None]:
        header = request.headers.get("authorization", "")
        token = header[7:].strip() if header.lower().startswith("bearer ") else None
        pin = request.headers.get("x-crew-pin")
        return token, pin, request.cookies.get(SESSION_COOKIE)

    def audit(who: str, request: Request, what: str | None = None) -> None:
        loop.event("audit", "info", f"{who} from {_client(request)}: {what or request.method} "
                   f"{request.url.path}", {"who": who, "client": _client(request),
                                           "method": request.method, "path": request.url.path})

    def require_write(request: Request) -> str:
        if not auth.configured:
            raise HttpError(403, "writes are disabled: no site token or crew PIN is configured")
        token, pin, session = credentials(request)
        result = auth.check(_client(request), token=token, pin=pin, session=session)
        if result.ok:
            audit(result.who, request)
            return result.who
        if result.retry_after_s > 0:
            raise HttpError(429, result.problem,
                            {"Retry-After": str(int(result.retry_after_s) + 1)})
        raise HttpError(401, result.problem, {"WWW-Authenticate": "Bearer"})

    def require_read(request: Request) -> None:
        if http.lan_read_only or _is_loopback(_client(request)):
            return
        require_write(request)

    read = [Depends(require_read)]

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:  # every LAN client gets the page, with the PIN login in it
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/static/{name}", include_in_schema=False)
    def static(name: str) -> FileResponse:
        if name not in STATIC_FILES:
            raise HttpError(404, f"no static file {name!r}")
        return FileResponse(STATIC / name, media_type=STATIC_FILES[name])

    @api.get("/health", summary="Liveness and what is degraded (503 when it cannot work)")
    def health() -> JSONResponse:
        out = loop.health.as_dict()
        out.update(led=loop.led.pattern, cycle=loop.cycle_no, version=__version__,
                   last_cycle_s=round(loop.timer.last_s.get("cycle", 0.0), 3),
                   tls_fingerprint=services.tls_fingerprint,
                   read_open=bool(http.lan_read_only))
        if loop.fleet is not None:
            out["fleet"] = loop.fleet.health()
        return JSONResponse(out, status_code=503 if out["status"] == "fault" else 200)

    @api.get("/certificate", summary="The box's CA certificate (PEM), for a phone to trust once")
    def certificate() -> Response:
        if services.tls_cert is None:
            raise HttpError(404, "this service is not serving HTTPS")
        from appliance.service.tls import trust_anchor

        return Response(trust_anchor(services.tls_cert), media_type="application/x-x509-ca-cert",
                        headers={"Content-Disposition": 'attachment; filename="framewright.crt"'})

    @api.get("/status", dependencies=read, summary="What the appliance is doing")
    def status() -> dict[str, Any]:
        return loop.status()

    @api.get("/state", dependencies=read, summary="state.json (contracts.md)")
    def state() -> dict[str, Any]:
        with loop.lock:
            current = loop.state
        if current is None:
            raise HttpError(503, "no state yet: the first cycle has not finished")
        return current

    @api.get("/plan", dependencies=read, summary="The plan in force")
    def plan() -> dict[str, Any]:
        with loop.lock:
            return {"cycle": loop.cycle_no, "plan": loop.plan_json, "frontier": loop.frontier,
                    "robots": loop.robots}

    @api.get("/confirmations", dependencies=read, summary="Stored crew confirmations")
    def confirmations(limit: int = 100) -> list[dict[str, Any]]:
        return [c.as_dict() for c in loop.store.confirmations(limit=max(1, min(limit, 1000)))]

    @api.get("/events", dependencies=read, summary="Live updates (server-sent events); ids are "
             "store event ids, so Last-Event-ID resumes across restarts")
    async def events(request: Request, after: int | None = None, once: bool = False) -> Response:
        last = request.headers.get("last-event-id", "")
        resume_from = int(last) if last.isdigit() else after
        queue = loop.hub.subscribe()
        if resume_from is not None:  # what this client missed, from the store
            rows = [r for r in loop.store.events(limit=REPLAY_LIMIT) if r["id"] > resume_from]
            backlog = [stored_event(r) for r in rows]
            seq = loop.hub.recent()[-1]["seq"] if loop.hub.recent() else 0
        else:
            backlog = loop.hub.recent()
            seq = backlog[-1]["seq"] if backlog else 0
        if once:
            loop.hub.unsubscribe(queue)
            return Response(b"".join(sse_event(e).encode() for e in backlog),
                            media_type="text/event-stream")

        async def stream() -> AsyncIterator[ServerSentEvent]:
            try:
                yield ServerSentEvent(retry=2000, sep=SSE_SEP)
                sent = max([e["id"] for e in backlog if e["id"] is not None] or [0])
                for e in backlog:
                    yield sse_event(e)
                while not loop.stopping.is_set():
                    try:
                        e = await asyncio.wait_for(queue.get(), timeout=1.0)
                    except asyncio.TimeoutError:
                        continue  # sse-starlette pings and notices a client gone
                    if e["seq"] <= seq or (e["id"] is not None and e["id"] <= sent):
                        continue  # already sent from the backlog
                    sent = e["id"] if e["id"] is not None else sent
                    yield sse_event(e)
            finally:
                loop.hub.unsubscribe(queue)

        return EventSourceResponse(stream(), sep=SSE_SEP, ping=KEEPALIVE_S,
                                   headers={"Cache-Control": "no-cache"})

    def _png(kind: str) -> Response:
        with loop.lock:
            key = (kind, frozenset(loop.installed), tuple(loop.frontier),
                   tuple(sorted(loop.assignments().items())),
                   tuple(sorted((c, v.action) for c, v in loop.overlay.active.items())),
                   loop.design_version)
            cached = image_cache.get(kind)
            if cached is None or cached[0] != key:
                design = loop.services.design
                if kind == "design":
                    rgb = render_state(design)
                else:
                    rgb = render_state(design, set(loop.installed), set(loop.frontier),
                                       loop.assignments(),
                                       {c: v.action for c, v in loop.overlay.active.items()})
                cached = (key, png_bytes(rgb))
                image_cache[kind] = cached
        return Response(cached[1], media_type="image/png", headers={"Cache-Control": "no-store"})

    @api.get("/design.png", dependencies=read, summary="The design image")
    def design_png() -> Response:
        return _png("design")

    @api.get("/state.png", dependencies=read, summary="The design coloured by status")
    def state_png() -> Response:
        return _png("state")

    @api.get("/metrics", dependencies=read, summary="Prometheus metrics")
    def metrics() -> PlainTextResponse:
        return PlainTextResponse(prometheus_text(loop), media_type="text/plain; version=0.0.4")

    @api.get("/session", summary="Whether this client may write (a PIN session or the token)")
    def session_info(request: Request) -> dict[str, Any]:
        session = request.cookies.get(SESSION_COOKIE)
        who = auth.session_label(session) if session else None
        return {"write": who is not None, "who": who, "pin_login": bool(auth.pin)}

    @api.post("/login", summary="Crew PIN -> session cookie for the status page")
    def login(body: LoginRequest, request: Request) -> JSONResponse:
        if not auth.pin:
            raise HttpError(403, "no crew PIN is configured")
        result = auth.check(_client(request), pin=body.pin)
        if not result.ok:
            if result.retry_after_s > 0:
                raise HttpError(429, result.problem,
                                {"Retry-After": str(int(result.retry_after_s) + 1)})
            raise HttpError(401, result.problem)
        session = auth.new_session(_client(request))
        audit(result.who, request, "login")
        response = JSONResponse({"ok": True})
        response.set_cookie(SESSION_COOKIE, session, httponly=True, samesite="strict",
                            max_age=12 * 3600, secure=request.url.scheme == "https")
        return response

    @api.post("/logout", summary="End this phone's PIN session")
    def logout(request: Request) -> JSONResponse:
        session = request.cookies.get(SESSION_COOKIE) or ""
        who = auth.session_label(session)
        ended = auth.end_session(session) if session else False
        if ended:
            audit(who or "pin session", request, "logout")
        response = JSONResponse({"ok": True, "ended": ended})
        response.delete_cookie(SESSION_COOKIE, httponly=True, samesite="strict",
                               secure=request.url.scheme == "https")
        return response

    @api.post("/confirm", summary="Confirm a component installed or removed (stored first)")
    def confirm(body: ConfirmRequest, who: str = Depends(require_write)) -> dict[str, Any]:
        try:
            conf = loop.confirm(body.component_id, body.action, body.request_id, who)
        except ReplayError as exc:
            raise HttpError(409, f"replay refused: {exc}") from None
        except BadInputError as exc:
            raise HttpError(404, exc.problem) from None
        except StoreError as exc:
            raise HttpError(503, f"not stored, try again: {exc}") from None
        return {"stored": True, "confirmation": conf.as_dict()}

    @api.get("/stops", dependencies=read, summary="Every stopped or held robot with its reason, and held members")
    def stops() -> dict[str, Any]:
        robots = loop.robots if isinstance(loop.robots, dict) else {}
        return {"stops": robots.get("stops", []), "held_members": robots.get("held_members", [])}

    @api.post("/acknowledge", summary="The crew acknowledges a stop (PIN; audited); refused "
              "with the reason while the fault has not cleared")
    def acknowledge(body: AcknowledgeRequest, who: str = Depends(require_write)) -> dict[str, Any]:
        from appliance.execution.safety.monitor import AcknowledgeRefused

        try:
            outcome = loop.acknowledge(body.target, body.action, who)
        except AcknowledgeRefused as exc:
            raise HttpError(409, f"refused: {exc}") from None
        return {"acknowledged": True, "target": body.target, "action": body.action,
                "by": who, "outcome": outcome}

    @api.post("/calibrate", status_code=202, summary="Recalibrate from the markers on the next frame")
    def calibrate(who: str = Depends(require_write)) -> dict[str, Any]:
        loop.request_calibration()
        loop.event("calibration", "info", f"calibration requested by {who}", durable=True)
        return {"queued": True, "calibration": loop.store.calibration()}

    if services.updates is not None:
        from appliance.updates.http import update_routes

        api.include_router(update_routes(services.updates, read, require_write, HttpError))
    app.include_router(api, prefix=API_PREFIX)
    app.include_router(api, include_in_schema=False)  # the paths of version 0.1
    return app
