"""Who may write: the site token, the crew PIN, sessions for phones and failed-attempt limits."""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import threading
import time
from collections import defaultdict, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


class Authenticator:
    """Constant-time checks of the token / PIN / session; failures locked out per client and
    globally, each lock-out twice as long as the one before (up to `max_lockout_s`)."""

    def __init__(self, token: str | None, pin: str | None, max_failures: int = 5,
                 window_s: float = 60.0, lockout_s: float = 60.0,
                 global_failures: int = 50, max_lockout_s: float = 3600.0) -> None:
        self.token = token
        self.pin = check_pin(pin) if pin is not None else None
        self.max_failures = max_failures
        self.window_s = window_s
        self.lockout_s = lockout_s
        self.global_failures = global_failures
        self.max_lockout_s = max_lockout_s
        self._failures: dict[str, deque[float]] = defaultdict(deque)
        self._locked_until: dict[str, float] = {}
        self._lockouts: dict[str, int] = defaultdict(int)  # lock-outs so far, per key
        self._sessions: dict[str, tuple[float, str]] = {}  # key -> (expiry, label)
        self._session_no = 0
        self.keeper: Any = None  # appliance.service.sessions.SessionKeeper: survive restarts
        self._lock = threading.Lock()
        self.lockout_log: list[tuple[str, float]] = []  # (who was locked out, for how long)

    @property
    def configured(self) -> bool:
        """Whether any credential exists (without one, writes are refused)."""
        return bool(self.token or self.pin)

    def locked(self, client: str) -> float:
        """Seconds the client must wait, 0 when it may try."""
        now = time.monotonic()
        with self._lock:
            until = self._locked_until.get(client, 0.0)
        return max(0.0, until - now)

    def _count(self, key: str, limit: int, now: float) -> float:
        """Record a failure under `key`; the lock-out in seconds when it reached `limit`."""
        times = self._failures[key]
        times.append(now)
        while times and now - times[0] > self.window_s:
            times.popleft()
        if len(times) < limit:
            return 0.0
        times.clear()
        wait = min(self.max_lockout_s, self.lockout_s * 2 ** self._lockouts[key])
        self._lockouts[key] += 1
        self._locked_until[key] = now + wait
        self.lockout_log.append((key, wait))
        return wait

    def _fail(self, client: str, problem: str) -> AuthResult:
        now = time.monotonic()
        with self._lock:
            wait = max(self._count(client, self.max_failures, now),
                       self._count("*", self.global_failures, now))
        if wait > 0:
            return AuthResult(False, problem=f"{problem}; too many failed attempts",
                              retry_after_s=wait)
        return AuthResult(False, problem=problem)

    def _succeeded(self, client: str) -> None:
        with self._lock:
            self._failures.pop(client, None)
            self._lockouts.pop(client, None)

    def check(self, client: str, token: str | None = None, pin: str | None = None,
              session: str | None = None) -> AuthResult:
        """Authenticate one request from `client` (its address)."""
        wait = self.locked(client)
        if wait > 0:
            return AuthResult(False, problem="too many failed attempts", retry_after_s=wait)
        if pin is not None and token is None:
            wait = self.locked("*")  # a guessing campaign from many addresses stops all PINs
            if wait > 0:
                return AuthResult(False, problem="too many failed PIN attempts on this box",
                                  retry_after_s=wait)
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

    def session_label(self, session: str) -> str | None:
        """Who a live session is (no failure is counted: the page asks this on load)."""
        with self._lock:
            found = next((v for k, v in self._sessions.items()
                          if hmac.compare_digest(k.encode(), session.encode())), None)
        if found is None and self.keeper is not None and session:
            kept = self.keeper.find(session)  # logged in before the service restarted
            if kept is not None:
                found = (time.monotonic() + kept[0] - time.time(), kept[1])
                with self._lock:
                    self._sessions[session] = found
        return found[1] if found is not None and found[0] > time.monotonic() else None

    def new_session(self, client: str = "") -> str:
        """A random session id for a phone that logged in with the PIN (audited by label)."""
        key = secrets.token_urlsafe(24)
        now = time.monotonic()
        with self._lock:
            self._session_no += 1
            label = f"pin session {self._session_no}" + (f" ({client})" if client else "")
            self._sessions = {k: v for k, v in self._sessions.items() if v[0] > now}
            self._sessions[key] = (now + SESSION_TTL_S, label)
        if self.keeper is not None:
            self.keeper.save(key, label, time.time() + SESSION_TTL_S)
        return key
