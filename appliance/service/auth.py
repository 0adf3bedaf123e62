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


class Authenticator:
    """Constant-time checks of the token / PIN / session and a per-client failure limit."""

    def __init__(self, token: str | None, pin: str | None, max_failures: int = 5,
                 window_s: float = 60.0, lockout_s: float = 60.0) -> None:
        self.token = token
        self.pin = pin
        self.max_failures = max_failures
        self.window_s = window_s
        self.lockout_s = lockout_s
        self._failures: dict[str, deque[float]] = defaultdict(deque)
        self._locked_until: dict[str, float] = {}
        self._sessions: dict[str, float] = {}
        self._lock = threading.Lock()

    @property
    def configured(self) -> bool:
        """Whether any credential exists (without one, writes are refused)."""
        return bool(self.token or self.pin)

    def locked(self, client: str) -> float:
        """Seconds the client must wait, 0 when it may try."""
        with self._lock:
            until = self._locked_until.get(client, 0.0)
        return max(0.0, until - time.monotonic())

    def _fail(self, client: str, problem: str) -> AuthResult:
        now = time.monotonic()
        with self._lock:
            times = self._failures[client]
            times.append(now)
            while times and now - times[0] > self.window_s:
                times.popleft()
            if len(times) >= self.max_failures:
                self._locked_until[client] = now + self.lockout_s
                times.clear()
                return AuthResult(False, problem=f"{problem}; too many failed attempts",
                                  retry_after_s=self.lockout_s)
        return AuthResult(False, problem=problem)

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
                return AuthResult(True, who="token")
            return self._fail(client, "wrong token")
        if pin is not None:
            if self.pin and hmac.compare_digest(pin.encode(), self.pin.encode()):
                return AuthResult(True, who="pin")
            return self._fail(client, "wrong PIN")
        with self._lock:
            expiry = next((exp for key, exp in self._sessions.items()
                           if hmac.compare_digest(key.encode(), (session or "").encode())), None)
        if expiry is not None and expiry > time.monotonic():
            return AuthResult(True, who="session")
        return self._fail(client, "unknown or expired session")

    def new_session(self) -> str:
        """A random session id for a phone that logged in with the PIN."""
        key = secrets.token_urlsafe(24)
        now = time.monotonic()
        with self._lock:
            self._sessions = {k: v for k, v in self._sessions.items() if v > now}
            self._sessions[key] = now + SESSION_TTL_S
        return key
