"""Crew access on the LAN: body cap before reading, PIN lock-outs per client (never of every
client), logout, same-origin writes, audited writes, HTTPS with a certificate phones accept,
and SSE ids that survive restarts."""

from __future__ import annotations

import shutil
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
from tests.browser import HAVE_BROWSER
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
                         max_lockout_s=1.0)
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


def test_fifty_guessing_addresses_lock_themselves_out_but_not_another_phone(svc):
    """The lock-out DoS of a global counter is gone: 50 source addresses (127.0.0.2-51) each
    fail until locked out, against the real uvicorn server; a phone that never guessed still
    logs in, and no table grows past its bound."""
    auth = Authenticator(TOKEN, PIN, max_failures=5, window_s=60, lockout_s=600,
                         max_clients=64)
    http = start_http(create_app(None, AppServices(svc.loop, auth)), "127.0.0.1", 0)
    try:
        for n in range(2, 52):
            with _client(http, f"127.0.0.{n}") as c:
                codes = [_login(c, f"{n:03d}{i:03d}") for i in range(8)]
                assert codes == [401] * 4 + [429] * 4, (n, codes)
                assert _login(c, PIN) == 429  # locked out, even with the right PIN
        assert len({who for who, _ in auth.lockout_log}) == 50 and auth.clients() == 50
        with _client(http, "127.0.0.60") as phone:
            assert _login(phone, PIN) == 200
            assert phone.get("/v1/session").json()["write"] is True
    finally:
        http.stop()


def test_client_table_is_bounded_and_a_locked_client_is_kept_longest():
    now = [1000.0]
    auth = Authenticator(None, PIN, max_failures=2, lockout_s=60, max_clients=10,
                         clock=lambda: now[0])
    auth.check("10.9.9.9", pin="000000")
    auth.check("10.9.9.9", pin="000000")  # locked out
    for n in range(500):
        auth.check(f"10.0.{n // 250}.{n % 250}", pin="000000")  # one failure each
        now[0] += 0.01
    assert auth.clients() == 10 and auth.locked("10.9.9.9") > 0


def test_lockouts_survive_a_restart_and_end_on_time(tmp_path):
    from appliance.service.sessions import SessionKeeper

    now = [5000.0]
    before = Authenticator(None, PIN, max_failures=3, lockout_s=120, clock=lambda: now[0])
    before.keeper = SessionKeeper(tmp_path / "fw.db")
    for _ in range(3):
        before.check("10.0.0.7", pin="000000")
    assert before.locked("10.0.0.7") == 120
    now[0] += 20
    after = Authenticator(None, PIN, max_failures=3, lockout_s=120, clock=lambda: now[0])
    after.keeper = SessionKeeper(tmp_path / "fw.db")  # the service restarted
    assert after.locked("10.0.0.7") == 100 and not after.check("10.0.0.7", pin=PIN).ok
    now[0] += 101
    assert after.check("10.0.0.7", pin=PIN).ok
    for _ in range(3):  # a success forgot the record: a short lock-out again
        after.check("10.0.0.7", pin="000000")
    assert after.locked("10.0.0.7") == 120


def test_logout_ends_the_session_here_and_after_a_restart(svc):
    assert _login(svc.client, PIN) == 200
    assert svc.client.get("/v1/session").json()["write"] is True
    session = svc.client.cookies["fw_session"]
    r = svc.client.post("/v1/logout")
    assert r.status_code == 200 and r.json()["ended"] is True
    assert "fw_session" not in svc.client.cookies
    svc.client.cookies.set("fw_session", session)  # a copied cookie after logout
    assert svc.client.get("/v1/session").json()["write"] is False
    assert svc.client.post("/v1/calibrate").status_code == 401


def test_a_new_pin_revokes_every_session(tmp_path):
    from appliance.service.sessions import SessionKeeper

    old = Authenticator(None, PIN)
    old.keeper = SessionKeeper(tmp_path / "fw.db")
    session = old.new_session("10.0.0.5")
    same = Authenticator(None, PIN)
    same.keeper = SessionKeeper(tmp_path / "fw.db")
    assert same.check("10.0.0.5", session=session).ok  # a restart keeps it
    new = Authenticator(None, "802211")  # the crew PIN was changed (provision, restart)
    new.keeper = SessionKeeper(tmp_path / "fw.db")
    assert not new.check("10.0.0.5", session=session).ok
    assert not same.keeper.find(session, same.pin_tag(session))  # deleted, not just refused


def test_writes_from_another_site_are_refused_by_origin_or_referer(svc):
    assert _login(svc.client, PIN) == 200
    body = {"component_id": "bottom_plate", "action": "installed", "request_id": "csrf-000001"}
    evil = {"Origin": "http://evil.example"}
    for path, kw in (("/v1/calibrate", {}), ("/v1/confirm", {"json": body}),
                     ("/v1/logout", {}), ("/v1/login", {"json": {"pin": PIN}})):
        r = svc.client.post(path, headers=evil, **kw)
        assert r.status_code == 403 and "cross-site" in r.json()["error"], path
    no_origin = httpx.Client(base_url=svc.http.url, trust_env=False,
                             cookies=svc.client.cookies)
    r = no_origin.post("/v1/calibrate")  # the cookie alone, no Origin nor Referer
    assert r.status_code == 403 and "without Origin or Referer" in r.json()["error"]
    r = no_origin.post("/v1/calibrate", headers={"Referer": svc.http.url + "index"})
    assert r.status_code == 202
    tool = httpx.Client(base_url=svc.http.url, trust_env=False)  # curl with the site token
    assert tool.post("/v1/calibrate", headers={"Authorization": f"Bearer {TOKEN}"}
                     ).status_code == 202
    assert svc.client.post("/v1/calibrate").status_code == 202  # the page itself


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
    ca = tmp_path / "tls" / "ca.crt"
    try:
        assert http.url.startswith("https://")
        ctx = ssl.create_default_context(cafile=str(ca))  # the phone, once it trusts the CA
        with httpx.Client(base_url=http.url, verify=ctx, trust_env=False) as c:
            assert c.get("/v1/health").json()["tls_fingerprint"] == tls.fingerprint
            assert c.get("/v1/certificate").content == ca.read_bytes()
        with pytest.raises(httpx.ConnectError):  # an untrusted client is not fooled
            httpx.get(http.url + "v1/health", trust_env=False)
    finally:
        http.stop()
    assert tls_for(svc.loop.settings.http, "127.0.0.1", tmp_path) is None  # loopback: plain
    assert tls_for(svc.loop.settings.http, "0.0.0.0", tmp_path) is not None  # LAN: HTTPS


def test_certificate_fields_are_what_phones_accept_and_it_is_renewed_by_the_same_ca(tmp_path):
    import datetime

    from cryptography import x509
    from cryptography.x509.oid import ExtendedKeyUsageOID

    from appliance.service.tls import box_names, lan_addresses, renew, renewal_reason

    folder = tmp_path / "tls"
    names, addresses = box_names("box7"), ["127.0.0.1", "192.168.40.17"]
    cert_path, _ = make_certificate(folder, names, addresses)
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    ca = x509.load_pem_x509_certificate((folder / "ca.crt").read_bytes())
    assert cert.not_valid_after_utc - cert.not_valid_before_utc <= datetime.timedelta(days=825)
    eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.SERVER_AUTH in eku
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["box7", "box7.local", "localhost"]
    assert [str(a) for a in san.get_values_for_type(x509.IPAddress)] == addresses
    assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    cert.verify_directly_issued_by(ca)
    limits = ca.extensions.get_extension_for_class(x509.NameConstraints).value
    assert x509.DNSName("box7.local") in limits.permitted_subtrees  # vouches for nobody else
    assert "127.0.0.1" in lan_addresses()
    assert renew(folder, names, addresses) is None  # fresh: kept
    assert "does not name 10.1.2.3" in renew(folder, names, ["127.0.0.1", "10.1.2.3"])
    later = datetime.datetime.now(datetime.timezone.utc) + datetime.timedelta(days=380)
    assert "expires on" in renewal_reason(cert_path, names, ["127.0.0.1", "10.1.2.3"], later)
    again = x509.load_pem_x509_certificate(cert_path.read_bytes())
    again.verify_directly_issued_by(ca)  # the same CA: phones need not trust anything again
    assert again.serial_number != cert.serial_number
    with pytest.raises(BadInputError, match="at most 825"):
        make_certificate(folder, names, addresses, days=3650)


@pytest.mark.skipif(shutil.which("certutil") is None or not HAVE_BROWSER,
                    reason="needs certutil (libnss3-tools) and Debian's chromium")
def test_the_page_loads_in_chromium_that_trusts_the_box_ca(svc, tmp_path):
    """A real trust path: the box's CA added to Chromium's NSS trust store (certutil), no
    --ignore-certificate-errors; the same browser refuses the page without it."""
    import subprocess

    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    from tests.browser import chrome

    cert, key = make_certificate(tmp_path / "tls", ["localhost"], ["127.0.0.1"])
    tls = tls_for(svc.loop.settings.http.model_copy(update={"tls": "on", "tls_cert": cert,
                                                            "tls_key": key}), "127.0.0.1", tmp_path)
    http = start_http(create_app(None, AppServices(svc.loop, Authenticator(TOKEN, PIN),
                                                   tls_fingerprint=tls.fingerprint,
                                                   tls_cert=tls.cert)), "127.0.0.1", 0, tls)
    trusting, plain = tmp_path / "phone", tmp_path / "stranger"
    nssdb = trusting / ".pki/nssdb"
    nssdb.mkdir(parents=True)
    subprocess.run(["certutil", "-N", "-d", f"sql:{nssdb}", "--empty-password"], check=True)
    subprocess.run(["certutil", "-A", "-d", f"sql:{nssdb}", "-n", "Framewright box", "-t",
                    "C,,", "-i", str(tmp_path / "tls/ca.crt")], check=True)
    plain.mkdir()
    url = http.url.replace("127.0.0.1", "localhost")
    try:
        for home, trusted in ((trusting, True), (plain, False)):
            driver = chrome(home / "profile", home=home)
            try:
                driver.get(url)
                if trusted:
                    WebDriverWait(driver, 20).until(
                        ec.presence_of_element_located((By.CSS_SELECTOR, "#title")))
                    assert driver.execute_script("return location.protocol") == "https:"
                else:
                    assert driver.find_elements(By.CSS_SELECTOR, "#title") == []
            finally:
                driver.quit()
    finally:
        http.stop()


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
