"""Who may write: the site token, the crew PIN, sessions for phones, per-client failed-attempt
limits and the same-origin check on every write."""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import stat
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from appliance.errors import BadInputError

SESSION_TTL_S = 12 * 3600.0


def read_secret(path: Path, what: str) -> str:
    """Read a secret file that only its owner (root or the service user) can read."""
    try:
        st = path.stat()
        text = path.read_text(encoding="utf-8").strip()
    except OSError as exc:
        raise BadInputError(path, f"cannot read the {what}: {exc.strerror or exc}") from None
    if stat.S_IMODE(st.st_mode) & 0o077:
        raise BadInputError(path, f"the {what} file is readable by group or others "
                                  f"(mode {stat.S_IMODE(st.st_mode):o}); chmod 600 it")
    if st.st_uid not in (0, os.getuid()):
        raise BadInputError(path, f"the {what} file belongs to uid {st.st_uid}, not root")
    if not text:
        raise BadInputError(path, f"the {what} file is empty")
    return text


def load_secret(credential: str, file: Path | None, what: str,
                environ: dict[str, str] | None = None) -> str | None:
    """A secret from $CREDENTIALS_DIRECTORY/<credential> (systemd LoadCredential=) or a file."""
    env = os.environ if environ is None else environ
    cred_dir = env.get("CREDENTIALS_DIRECTORY")
    if cred_dir:
        path = Path(cred_dir) / credential
        if path.exists():
            text = path.read_text(encoding="utf-8").strip()  # systemd made it private
            if not text:
                raise BadInputError(path, f"the {what} credential is empty")
            return text
    if file is not None:
        return read_secret(file, what)
    return None


@dataclass
class AuthResult:
    """The outcome of one authentication attempt."""

    ok: bool
    who: str = ""
    problem: str = ""
    retry_after_s: float = 0.0


MIN_PIN_DIGITS = 6


def check_pin(pin: str, source: str = "crew PIN") -> str:
    """A crew PIN is at least 6 digits (a 4-digit PIN falls to 10,000 guesses)."""
    if not pin.isdigit() or len(pin) < MIN_PIN_DIGITS:
        raise BadInputError(source, f"the crew PIN must be at least {MIN_PIN_DIGITS} digits")
    return pin


@dataclass
class ClientRecord:
    """One client's recent failures and its lock-out (wall-clock times, kept across restarts)."""

    failures: list[float] = field(default_factory=list)
    lockouts: int = 0  # lock-outs so far: the next one is twice as long
    locked_until: float = 0.0
    last: float = 0.0


class Authenticator:
    """Constant-time checks of the token / PIN / session. Failures are limited per client
    only: a client that fails `max_failures` times in `window_s` is locked out, each lock-out
    twice the one before (up to `max_lockout_s`), so no number of guessing addresses can lock
    another client out. At most `max_clients` clients are remembered (the ones whose lock-out
    is over go first); with a keeper the records survive a restart."""

    def __init__(self, token: str | None, pin: str | None, max_failures: int = 5,
                 window_s: float = 60.0, lockout_s: float = 60.0,
                 global_failures: int | None = None, max_lockout_s: float = 3600.0,
                 max_clients: int = 4096, clock: Callable[[], float] = time.time) -> None:
        del global_failures  # no longer used: a global lock-out let anyone lock every phone out
        self.token = token
        self.pin = check_pin(pin) if pin is not None else None
        self.max_failures = max_failures
        self.window_s = window_s
        self.lockout_s = lockout_s
        self.max_lockout_s = max_lockout_s
        self.max_clients = max_clients
        self.clock = clock
        self._clients: OrderedDict[str, ClientRecord] = OrderedDict()
        self._sessions: OrderedDict[str, tuple[float, str]] = OrderedDict()  # key -> (expiry, label)
        self._session_no = 0
        self._keeper: Any = None
        self._lock = threading.Lock()
        self.lockout_log: deque[tuple[str, float]] = deque(maxlen=1000)  # (client, seconds)

    @property
    def keeper(self) -> Any:
        """appliance.service.sessions.SessionKeeper: sessions and lock-outs survive restarts."""
        return self._keeper

    @keeper.setter
    def keeper(self, keeper: Any) -> None:
        self._keeper = keeper
        if keeper is None:
            return
        now = self.clock()
        with self._lock:
            for client, rec in keeper.lockouts(now - self._forget_after_s(), now):
                self._clients[client] = rec
            self._bound(now)

    @property
    def configured(self) -> bool:
        """Whether any credential exists (without one, writes are refused)."""
        return bool(self.token or self.pin)

    def _forget_after_s(self) -> float:
        """A client quiet this long starts again from a short lock-out."""
        return max(self.window_s, 2 * self.max_lockout_s)

    def locked(self, client: str) -> float:
        """Seconds the client must wait, 0 when it may try."""
        with self._lock:
            rec = self._clients.get(client)
        return max(0.0, rec.locked_until - self.clock()) if rec is not None else 0.0

    def clients(self) -> int:
        """How many clients are remembered (bounded by max_clients)."""
        with self._lock:
            return len(self._clients)

    def _bound(self, now: float) -> None:
        """Forget quiet clients, then the least recently seen unlocked ones, to max_clients."""
        stale = [c for c, r in self._clients.items()
                 if r.locked_until <= now and now - r.last > self._forget_after_s()]
        for c in stale:
            del self._clients[c]
        while len(self._clients) > self.max_clients:
            unlocked = next((c for c, r in self._clients.items() if r.locked_until <= now), None)
            victim = unlocked if unlocked is not None else min(
                self._clients, key=lambda c: self._clients[c].locked_until)
            del self._clients[victim]
            if self._keeper is not None:
                self._keeper.forget_client(victim)

    def _fail(self, client: str, problem: str) -> AuthResult:
        now = self.clock()
        with self._lock:
            rec = self._clients.pop(client, None) or ClientRecord()
            self._clients[client] = rec  # most recently seen last
            rec.last = now
            rec.failures = [t for t in rec.failures if now - t <= self.window_s] + [now]
            wait = 0.0
            if len(rec.failures) >= self.max_failures:
                rec.failures = []
                wait = min(self.max_lockout_s, self.lockout_s * 2 ** min(rec.lockouts, 30))
                rec.lockouts += 1
                rec.locked_until = now + wait
                self.lockout_log.append((client, wait))
            self._bound(now)
            if self._keeper is not None:
                self._keeper.save_client(client, rec)
        if wait > 0:
            return AuthResult(False, problem=f"{problem}; too many failed attempts",
                              retry_after_s=wait)
        return AuthResult(False, problem=problem)

    def _succeeded(self, client: str) -> None:
        with self._lock:
            found = self._clients.pop(client, None)
        if found is not None and self._keeper is not None:
            self._keeper.forget_client(client)

    def check(self, client: str, token: str | None = None, pin: str | None = None,
              session: str | None = None) -> AuthResult:
        """Authenticate one request from `client` (its address)."""
        wait = self.locked(client)
        if wait > 0:
            return AuthResult(False, problem="too many failed attempts", retry_after_s=wait)
        if not (token or pin or session):
            return AuthResult(False, problem="credentials required (Bearer token, PIN or session)")
        if token is not None:
            if self.token and hmac.compare_digest(token.encode(), self.token.encode()):
                self._succeeded(client)
                return AuthResult(True, who="token")
            return self._fail(client, "wrong token")
        if pin is not None:
            if self.pin and hmac.compare_digest(pin.encode(), self.pin.encode()):
                self._succeeded(client)
                return AuthResult(True, who="pin")
            return self._fail(client, "wrong PIN")
        label = self.session_label(session or "")
        if label is not None:
            return AuthResult(True, who=label)
        return self._fail(client, "unknown or expired session")

    def pin_tag(self, session: str) -> str:
        """Ties a session to the PIN it was made with: a new PIN makes every old session void
        (the tag of a session cannot be checked, nor the PIN guessed, without the session id)."""
        return hashlib.sha256(f"{self.pin or ''}\0{session}".encode()).hexdigest()[:32]

    def session_label(self, session: str) -> str | None:
        """Who a live session is (no failure is counted: the page asks this on load)."""
        if not session:
            return None
        now = self.clock()
        with self._lock:
            found = next((v for k, v in self._sessions.items()
                          if hmac.compare_digest(k.encode(), session.encode())), None)
        if found is None and self._keeper is not None:
            kept = self._keeper.find(session, self.pin_tag(session))  # made before a restart
            if kept is not None:
                found = kept
                with self._lock:
                    self._sessions[session] = found
        return found[1] if found is not None and found[0] > now else None

    def new_session(self, client: str = "") -> str:
        """A random session id for a phone that logged in with the PIN (audited by label)."""
        key = secrets.token_urlsafe(24)
        now = self.clock()
        with self._lock:
            self._session_no += 1
            label = f"pin session {self._session_no}" + (f" ({client})" if client else "")
            for k in [k for k, v in self._sessions.items() if v[0] <= now]:
                del self._sessions[k]
            self._sessions[key] = (now + SESSION_TTL_S, label)
            while len(self._sessions) > self.max_clients:
                self._sessions.popitem(last=False)
        if self._keeper is not None:
            self._keeper.save(key, label, now + SESSION_TTL_S, self.pin_tag(key))
        return key

    def end_session(self, session: str) -> bool:
        """Log out: the session is gone here and in the keeper; True when it was live."""
        with self._lock:
            found = self._sessions.pop(session, None)
        kept = self._keeper.delete(session) if self._keeper is not None and session else False
        return found is not None or bool(kept)


def same_origin(headers: dict[str, str], cookie: str = "fw_session") -> str | None:
    """Why a state-changing request may come from another site's page, or None. A request
    naming an origin (Origin, else Referer) must name this host; one naming none is refused
    only when it rides on the session cookie alone (a browser always names the origin of a
    page's POST; curl with a token or PIN header cannot be made to write by another page)."""
    host = headers.get("host", "")
    source = headers.get("origin") or headers.get("referer")
    if source is None:
        ambient = f"{cookie}=" in headers.get("cookie", "")
        if ambient and "authorization" not in headers and "x-crew-pin" not in headers:
            return "a write without Origin or Referer is refused (cross-site request?)"
        return None
    parts = urlsplit(source)
    if source == "null" or not parts.netloc:
        return f"a write from origin {source!r} is refused (cross-site)"
    if parts.netloc.lower() != host.lower() or parts.scheme not in ("http", "https"):
        return f"a write from {parts.scheme}://{parts.netloc} to {host} is refused (cross-site)"
    return None


class OriginCheck:
    """ASGI middleware: every POST/PUT/PATCH/DELETE must come from the box's own page
    (`same_origin`); SameSite cookies alone leave bodyless POSTs from other sites open."""

    WRITES = frozenset({"POST", "PUT", "PATCH", "DELETE"})

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] == "http" and scope.get("method") in self.WRITES:
            headers = {k.decode("latin-1").lower(): v.decode("latin-1")
                       for k, v in scope.get("headers") or []}
            problem = same_origin(headers)
            if problem is not None:
                body = json.dumps({"error": problem}).encode()
                await send({"type": "http.response.start", "status": 403,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"content-length", str(len(body)).encode())]})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)
