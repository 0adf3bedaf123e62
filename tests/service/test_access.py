"""Crew access on the LAN: body cap before reading, PIN lock-outs per client and globally,
audited writes, HTTPS with the box's certificate, and SSE ids that survive restarts."""

from __future__ import annotations

import socket
import ssl

import httpx
import pytest

from appliance.errors import BadInputError
from appliance.service.app import AppServices, create_app
from appliance.service.auth import Authenticator
from appliance.service.hub import EventHub
from appliance.service.runner import start_http
from appliance.service.tls import fingerprint, make_certificate, tls_for
from appliance.state.store import Store
from tests.service.conftest import PIN, TOKEN


def test_short_or_non_digit_pins_are_refused():
    for bad in ("4711", "12345", "abcdef", "12 456"):
        with pytest.raises(BadInputError, match="at least 6 digits"):
            Authenticator(None, bad)


def test_ten_megabyte_post_is_refused_before_it_is_read(svc):
    host, port = svc.http.url.split("//")[1].rstrip("/").split(":")
    with socket.create_connection((host, int(port)), timeout=5) as s:
        s.sendall(b"POST /v1/confirm HTTP/1.1\r\nHost: box\r\nContent-Type: application/json\r\n"
                  b"Content-Length: 10485760\r\n\r\n")  # headers only: not one body byte sent
        reply = b""
        while chunk := s.recv(4096):  # the box answers and closes without waiting for a body
            reply += chunk
        reply = reply.decode()
    assert reply.startswith("HTTP/1.1 413") and "larger than" in reply
    chunked = svc.client.post("/v1/login", content=iter([b"x" * 65536] * 3),
                              headers={"Content-Type": "application/json"})
    assert chunked.status_code == 413


def _login(client: httpx.Client, pin: str) -> int:
    return client.post("/v1/login", json={"pin": pin}).status_code


@pytest.fixture
def limited(svc):
    """The running service with lock-outs short enough to wait for."""
    auth = Authenticator(TOKEN, PIN, max_failures=5, window_s=60, lockout_s=0.3,
                         global_failures=200, max_lockout_s=1.0)
    http = start_http(create_app(None, AppServices(svc.loop, auth)), "127.0.0.1", 0)
    yield http, auth
    http.stop()


def _client(http, address: str) -> httpx.Client:
    transport = httpx.HTTPTransport(local_address=address)
    return httpx.Client(base_url=http.url, transport=transport, timeout=10, trust_env=False)


def _wait_unlocked(auth: Authenticator, key: str) -> None:
    import time

    time.sleep(auth.locked(key) + 0.01)  # the lock-out itself is the behaviour under test


def test_thousand_wrong_pins_from_one_client_lock_it_out_with_growing_waits(limited):
    http, auth = limited
    with _client(http, "127.0.0.1") as c:
        codes = [_login(c, f"{i:06d}") for i in range(1000)]
        waits = [w for who, w in auth.lockout_log if who == "127.0.0.1"]
        assert codes[:5] == [401] * 4 + [429]  # the 5th failure locks the phone out
        assert codes.count(401) <= 5 * len(waits) and codes.count(429) >= 1000 - 5 * len(waits)
        assert waits[:3] == [0.3, 0.6, 1.0][:len(waits[:3])] and max(waits) <= 1.0  # growing
        while auth.locked("127.0.0.1") == 0:  # the last lock-out may have just run out
            _login(c, "000000")
        assert _login(c, PIN) == 429  # the right PIN too, while locked out
        _wait_unlocked(auth, "127.0.0.1")
        assert _login(c, PIN) == 200


def test_wrong_pins_from_many_clients_lock_every_pin_login_then_it_works_again(limited):
    http, auth = limited
    results = [auth.check(f"10.0.{n % 250}.{n // 250}", pin=f"{n:06d}") for n in range(1000)]
    checked = sum(1 for r in results if r.retry_after_s == 0)  # guesses actually compared
    global_waits = [w for who, w in auth.lockout_log if who == "*"]
    assert global_waits and checked <= auth.global_failures * len(global_waits)
    assert all(r.problem.startswith("too many") for r in results[checked + 5:])
    n = 0
    while auth.locked("*") == 0 and n < 10_000:  # the last global lock-out may have run out
        auth.check(f"10.1.{n % 250}.{n // 250}", pin="000001")
        n += 1
    with _client(http, "127.0.0.9") as c:  # a phone that never guessed: PIN logins are locked
        assert _login(c, PIN) == 429
        ok = c.get("/v1/status", headers={"Authorization": f"Bearer {TOKEN}"})
        assert ok.status_code == 200  # ... but the site token still works
        _wait_unlocked(auth, "*")
        assert _login(c, PIN) == 200


def test_every_write_is_audited_with_who_address_and_time(svc):
    svc.cycle()
    assert svc.client.post("/v1/login", json={"pin": PIN}).status_code == 200
    r = svc.client.post("/v1/confirm", json={"component_id": "bottom_plate", "action": "installed",
                                             "request_id": "tap-audit-0001"})
    assert r.status_code == 200
    audits = [e for e in svc.store.events() if e["kind"] == "audit"]
    assert [a["data"]["path"] for a in audits] == ["/v1/login", "/v1/confirm"]
    assert audits[-1]["data"]["client"] == "127.0.0.1" and audits[-1]["created"] > 0
    assert audits[-1]["data"]["who"].startswith("pin session 1 (127.0.0.1)")
    assert svc.store.confirmations()[-1].who == audits[-1]["data"]["who"]


def test_https_with_the_box_certificate_and_fingerprint_on_health(svc, tmp_path):
    cert, key = make_certificate(tmp_path / "tls", addresses=["127.0.0.1"])
    http_settings = svc.loop.settings.http.model_copy(update={"tls": "on", "tls_cert": cert,
                                                              "tls_key": key})
    tls = tls_for(http_settings, "127.0.0.1", tmp_path)
    assert tls is not None and tls.fingerprint == fingerprint(cert)
    assert (key.stat().st_mode & 0o777) == 0o600
    app = create_app(None, AppServices(svc.loop, Authenticator(TOKEN, PIN),
                                       tls_fingerprint=tls.fingerprint, tls_cert=tls.cert))
    http = start_http(app, "127.0.0.1", 0, tls)
    try:
        assert http.url.startswith("https://")
        ctx = ssl.create_default_context(cafile=str(cert))  # the phone, once it trusts the cert
        with httpx.Client(base_url=http.url, verify=ctx, trust_env=False) as c:
            assert c.get("/v1/health").json()["tls_fingerprint"] == tls.fingerprint
            assert c.get("/v1/certificate").content == cert.read_bytes()
        with pytest.raises(httpx.ConnectError):  # an untrusted client is not fooled
            httpx.get(http.url + "v1/health", trust_env=False)
    finally:
        http.stop()
    assert tls_for(svc.loop.settings.http, "127.0.0.1", tmp_path) is None  # loopback: plain
    assert tls_for(svc.loop.settings.http, "0.0.0.0", tmp_path) is not None  # LAN: HTTPS


def test_sse_ids_come_from_the_store_and_keep_growing_across_restarts(tmp_path):
    store = Store(tmp_path / "fw.db")
    hub = EventHub()
    first = [hub.publish("x", row, event_id=row["id"])["id"]
             for row in (store.add_event("x", "info", f"e{i}") for i in range(3))]
    store.close()
    store, hub = Store(tmp_path / "fw.db"), EventHub()  # the service restarted
    again = hub.publish("x", (row := store.add_event("x", "info", "after")), event_id=row["id"])
    assert again["id"] > max(first)
    assert hub.publish("cycle", {"cycle": 1})["id"] is None  # not stored: no SSE id


def test_pin_session_survives_a_restart_but_only_its_digest_is_stored(tmp_path):
    import sqlite3

    from appliance.service.sessions import SessionKeeper

    before = Authenticator(None, PIN)
    before.keeper = SessionKeeper(tmp_path / "fw.db")
    session = before.new_session("10.0.0.5")
    after = Authenticator(None, PIN)  # the service restarted
    after.keeper = SessionKeeper(tmp_path / "fw.db")
    assert after.check("10.0.0.5", session=session).who == "pin session 1 (10.0.0.5)"
    assert not after.check("10.0.0.5", session=session[:-1] + ("y" if session.endswith("x") else "x")).ok
    stored = sqlite3.connect(tmp_path / "fw.db").execute("SELECT * FROM crew_sessions").fetchall()
    assert session not in str(stored)
