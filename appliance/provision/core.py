"""The provisioning context: where files go under --root, and idempotent writers."""

from __future__ import annotations

import argparse
import os
import secrets
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from appliance.errors import FramewrightError


class ProvisionError(FramewrightError):
    """Provisioning cannot go on (a file cannot be written, an answer is invalid)."""


@dataclass
class Provision:
    """What every step sees: the parsed flags, the target root and what was done."""

    args: argparse.Namespace
    root: Path = Path("/")
    changed: list[Path] = field(default_factory=list)
    kept: list[Path] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)  # what earlier steps decided

    @property
    def etc(self) -> Path:
        """/etc/framewright under the root."""
        return self.under("/etc/framewright")

    @property
    def credentials(self) -> Path:
        """The root-only folder systemd's LoadCredential= reads from."""
        return self.etc / "credentials"

    def under(self, path: str | Path) -> Path:
        """An absolute box path placed under --root."""
        return self.root / str(path).lstrip("/")

    def on_box(self, path: Path) -> Path:
        """The path as the box will see it (without --root)."""
        return Path("/") / path.relative_to(self.root)

    def write(self, path: Path, text: str, mode: int = 0o644, replace: bool = False) -> bool:
        """Write a file atomically unless it already has this text; an existing file with other
        text is kept unless `replace`. Returns True when the file was written."""
        if path.exists():
            try:
                same = path.read_text(encoding="utf-8") == text
            except (OSError, UnicodeDecodeError):
                same = False
            if same or not replace:
                if same and (path.stat().st_mode & 0o777) != mode:
                    os.chmod(path, mode)
                self.kept.append(path)
                return False
        self._atomic(path, text.encode(), mode)
        self.changed.append(path)
        return True

    def secret(self, name: str, make: str, rotate: bool = False) -> tuple[Path, str, bool]:
        """A root-only credential file: kept as it is (mode fixed to 0600) unless `rotate`.
        Returns (path, value, created)."""
        self.private_dir(self.credentials)
        path = self.credentials / name
        if path.exists() and not rotate:
            value = path.read_text(encoding="utf-8").strip()
            if value:
                os.chmod(path, 0o600)
                self.kept.append(path)
                return path, value, False
        self._atomic(path, (make + "\n").encode(), 0o600)
        self.changed.append(path)
        return path, make, True

    def private_dir(self, path: Path) -> None:
        """A folder only root may enter."""
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
        os.chmod(path, 0o700)

    def _atomic(self, path: Path, data: bytes, mode: int) -> None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
            try:
                os.fchmod(fd, mode)  # never readable by others, not even for a moment
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        except OSError as exc:
            raise ProvisionError(f"{path}: cannot write: {exc.strerror or exc}") from None


def new_token() -> str:
    """A site token: 32 random bytes, URL-safe."""
    return secrets.token_urlsafe(32)


def new_pin(digits: int) -> str:
    """A crew PIN of `digits` random digits (leading zeros allowed)."""
    return f"{secrets.randbelow(10**digits):0{digits}d}"
