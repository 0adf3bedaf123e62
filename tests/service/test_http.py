"""Every endpoint over a real HTTP server on loopback."""

from __future__ import annotations

import json
import re

import httpx

from tests.service.conftest import PIN, bearer


def _confirm(svc, cid, action="installed", rid="tap-00000001", headers=None):
    body = {"component_id": cid, "action": action, "request_id": rid}
    return svc.client.post("/confirm", json=body, headers=bearer() if headers is None else headers)


def test_health_status_state_and_plan_after_a_cycle(svc):
    assert svc.client.get("/health").json()["status"] == "booting"
    assert svc.client.get("/state").status_code == 503
    svc.cycle()
    health = svc.client.get("/health").json()
    assert health["status"] == "ok" and health["led"] == "running"
    assert health["parts"]["camera"]["status"] == "ok"
    status = svc.client.get("/status").json()
    assert status["frontier"] == ["bottom_plate"] and status["cycle"] == 1
    state = svc.client.get("/state").json()
    assert len(state["components"]) == 27 and state["installed"] == []
    assert {c["status"] for c in state["components"]} == {"uninstalled"}
    plan = svc.client.get("/plan").json()
    assert [a["component_id"] for a in plan["plan"]["assignments"]] == ["bottom_plate"]


def test_confirm_is_stored_before_the_reply_and_reaches_the_state(svc):
    svc.cycle()
    r = _confirm(svc, "bottom_plate")
    assert r.status_code == 200 and r.json()["stored"] is True
    assert [c.component_id for c in svc.store.confirmations()] == ["bottom_plate"]
    svc.cycle()
    state = svc.client.get("/state").json()
    assert "bottom_plate" in state["installed"]
    comp = next(c for c in state["components"] if c["component_id"] == "bottom_plate")
    assert comp["confirmed"] == "installed"
    assert "stud_1" in svc.client.get("/status").json()["frontier"]


def test_confirmation_triggers_replanning_like_a_human_event(svc):
    svc.cycle()
    _confirm(svc, "bottom_plate")
    svc.cycle()
    assert svc.loop.counters["replans"] == 1
    kinds = [e["kind"] for e in svc.store.events()]
    assert "replan" in kinds


def test_unknown_id_malformed_body_and_replay_get_4xx_and_change_nothing(svc):
    svc.cycle()
    assert _confirm(svc, "stud_99").status_code == 404
    assert "unknown component_id" in _confirm(svc, "stud_99").json()["error"]
    bad = svc.client.post("/confirm", json={"component_id": "stud_1"}, headers=bearer())
    assert bad.status_code == 422 and "action" in bad.json()["error"]
    bad = svc.client.post("/confirm", content=b"{not json", headers=bearer())
    assert bad.status_code == 422
    assert _confirm(svc, "bottom_plate", rid="tap-replay-1").status_code == 200
    replay = _confirm(svc, "bottom_plate", action="removed", rid="tap-replay-1")
    assert replay.status_code == 409 and "replay" in replay.json()["error"]
    assert [(c.component_id, c.action) for c in svc.store.confirmations()] == [
        ("bottom_plate", "installed")]


def test_writes_need_credentials_and_failed_attempts_are_rate_limited(svc):
    assert _confirm(svc, "bottom_plate", headers={}).status_code == 401
    wrong = {"X-Crew-PIN": "0000"}
    codes = [_confirm(svc, "bottom_plate", rid=f"tap-wrong-{i}", headers=wrong).status_code
             for i in range(3)]
    assert codes[:2] == [401, 401] and codes[2] == 429
    locked = _confirm(svc, "bottom_plate", rid="tap-right-1", headers={"X-Crew-PIN": PIN})
    assert locked.status_code == 429 and "Retry-After" in locked.headers
    assert svc.store.confirmations() == []


def test_pin_login_gives_a_session_cookie_that_can_confirm(svc):
    assert svc.client.post("/login", json={"pin": PIN}).status_code == 200
    assert "fw_session" in svc.client.cookies
    assert _confirm(svc, "bottom_plate", headers={}).status_code == 200


def test_calibrate_is_queued_and_needs_auth(svc):
    assert svc.client.post("/calibrate").status_code == 401
    r = svc.client.post("/calibrate", headers=bearer())
    assert r.status_code == 202 and r.json()["queued"] is True
    svc.cycle()  # the test camera cannot calibrate: an attention event says so
    assert any(e["kind"] == "calibration" and "cannot" in e["message"]
               for e in svc.store.events())


def test_images_are_pngs_and_state_image_changes_with_the_state(svc):
    svc.cycle()
    design = svc.client.get("/design.png")
    before = svc.client.get("/state.png")
    assert design.headers["content-type"] == "image/png" and design.content[:4] == b"\x89PNG"
    _confirm(svc, "bottom_plate")
    svc.cycle()
    after = svc.client.get("/state.png")
    assert after.content[:4] == b"\x89PNG" and after.content != before.content


def test_metrics_are_prometheus_text_with_stage_latency_and_replans(svc):
    svc.cycle(2)
    text = svc.client.get("/metrics").text
    assert '# TYPE framewright_stage_seconds summary' in text
    assert 'framewright_stage_seconds_count{stage="cycle"} 2' in text
    assert "framewright_replans_total 0" in text
    assert "framewright_backend_fallbacks_total" in text


def test_events_stream_delivers_live_server_sent_events(svc):
    svc.cycle()
    with svc.client.stream("GET", "/events") as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        lines = stream.iter_lines()
        _confirm(svc, "bottom_plate")
        seen = []
        for line in lines:
            if line.startswith("data: "):
                seen.append(json.loads(line[6:]))
                if seen[-1]["kind"] == "confirmation":
                    break
    assert seen[0]["kind"] == "cycle"
    assert seen[-1]["data"]["data"]["component_id"] == "bottom_plate"


def test_events_once_returns_the_stored_events_after_an_id(svc):
    svc.cycle(3)
    for n in range(3):
        svc.loop.event("attention", "info", f"note {n}")
    first = svc.store.events()[-3]["id"]
    text = svc.client.get("/events", params={"once": True, "after": first}).text
    ids = [int(line[4:]) for line in text.splitlines() if line.startswith("id: ")]
    assert ids == [first + 1, first + 2]


def test_api_docs_work_offline_from_the_box_s_own_swagger_ui(svc):
    page = svc.client.get("/docs")
    assert page.status_code == 200 and "SwaggerUIBundle" in page.text
    assets = re.findall(r'(?:src|href)="([^"]+)"', page.text)
    assert assets and all(a.startswith("/docs/assets/") for a in assets)  # no CDN
    for asset in assets:
        assert svc.client.get(asset).status_code == 200, asset
    assert svc.client.get("/v1/openapi.json").json()["openapi"].startswith("3.")


def test_status_page_and_its_assets_are_served_by_the_box(svc):
    page = svc.client.get("/")
    assert page.status_code == 200 and "/static/app.js" in page.text
    assert "http" not in page.text.replace("http-equiv", "")  # no CDN, no external URL
    assert svc.client.get("/static/app.js").headers["content-type"].startswith("text/javascript")
    assert svc.client.get("/static/style.css").status_code == 200
    assert svc.client.get("/static/../settings.py").status_code == 404


def test_openapi_is_served_under_the_stable_prefix_and_lists_every_endpoint(svc):
    paths = set(svc.client.get("/v1/openapi.json").json()["paths"])
    assert {"/v1/health", "/v1/status", "/v1/state", "/v1/plan", "/v1/events", "/v1/design.png",
            "/v1/state.png", "/v1/metrics", "/v1/confirm", "/v1/calibrate"} <= paths
    assert svc.client.get("/docs").status_code == 200  # offline Swagger UI, on by default
    old, new = svc.client.get("/status").json(), svc.client.get("/v1/status").json()
    old.pop("uptime_s"), new.pop("uptime_s")  # the clock moves between the two reads
    assert old == new


def _lan_get(app, path, headers=None):
    """A request that arrives from a LAN address (the ASGI app with another client address)."""
    import asyncio

    async def go():
        transport = httpx.ASGITransport(app=app, client=("10.1.2.3", 50000))
        async with httpx.AsyncClient(transport=transport, base_url="http://box") as c:
            return await c.get(path, headers=headers or {})

    return asyncio.run(go())


def test_reads_from_the_lan_need_credentials_unless_opened_by_configuration(svc):
    from appliance.service.app import AppServices, create_app
    from appliance.service.auth import Authenticator

    auth = Authenticator("tok-lan-000000", "471100")
    svc.loop.settings.http.lan_read_only = False
    closed = create_app(None, AppServices(svc.loop, auth))
    assert _lan_get(closed, "/status").status_code == 401
    assert _lan_get(closed, "/status", {"X-Crew-PIN": "471100"}).status_code == 200
    assert _lan_get(closed, "/health").status_code == 200  # liveness is always open
    assert _lan_get(closed, "/").status_code == 200  # and the page, with its PIN login
    assert _lan_get(closed, "/static/app.js").status_code == 200
    svc.loop.settings.http.lan_read_only = True
    opened = create_app(None, AppServices(svc.loop, auth))
    assert _lan_get(opened, "/status").status_code == 200
    assert svc.client.get("/status").status_code == 200  # loopback reads are always allowed
