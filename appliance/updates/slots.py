"""Software slots: each release in its own folder, a `current` link switched atomically, and an
automatic way back, as RAUC and Mender do for whole images.

Layout under the prefix (default /opt/framewright): ``releases/<version>/`` (the .deb's
``opt/framewright/`` tree plus ``venv/``, built from that tree's own wheels and
requirements.lock with no index; a release without a requirements.lock, as the tests' tiny
packages, gets no venv), ``current`` -> ``releases/<version>`` (the unit's ExecStart= runs
``current/venv/bin/framewright``), and ``slots.json``: the
release being tried, its boot counter and deadline, the last good one and the software floor.

Everything here is root's: the service never writes under the prefix. It asks for a change
through its spool (appliance/updates/spool.py) and the root helper (`framewright update
apply`, framewright-updater.service) calls `install`, `switch`, `mark_good` and `rollback`.
`switch` writes the trial state durably before `current` moves, so a power cut between the
two still leaves a release that is on trial; `boot()` (ExecStartPre=+, root) counts each start
and rolls back when the counter runs out or the deadline has passed, and the unit's OnFailure=
runs `framewright update rollback` when systemd gives up. The floor (the highest release ever
marked good) is never undercut except by a switch that names the older version (audited).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from appliance.updates.bundle import Verified, version_key
from appliance.updates.errors import BundleRefused, SlotError

PACKAGE = "framewright"
DEB_ROOT = Path("opt/framewright")
LOCK = "requirements.lock"
COMPLETE = "venv/.complete"


@dataclass
class SlotState:
    """What slots.json holds."""

    good: str | None = None
    trying: str | None = None
    previous: str | None = None
    boots: int = 0
    deadline: float | None = None
    healthy_cycles: int = 0
    last_rollback: str | None = None
    rolled_back_at: float | None = None
    floor: str | None = None  # no release older than this without an explicit downgrade
    expect_up: list[str] | None = None  # parts up before the switch: up again to be good
    downgrade_by: str | None = None  # who asked for the release on trial below the floor


class Slots:
    """The releases under one prefix."""

    def __init__(self, prefix: Path, max_boots: int = 3, deadline_s: float = 300.0,
                 good_after_cycles: int = 20) -> None:
        self.prefix, self.max_boots = Path(prefix), max_boots
        self.deadline_s, self.good_after_cycles = deadline_s, good_after_cycles
        self.releases = self.prefix / "releases"
        self.current_link = self.prefix / "current"
        self.state_file = self.prefix / "slots.json"

    # -- state ----------------------------------------------------------------------------
    def state(self) -> SlotState:
        """slots.json (empty when none yet)."""
        try:
            return SlotState(**json.loads(self.state_file.read_text(encoding="utf-8")))
        except FileNotFoundError:
            return SlotState(good=self.current())
        except (OSError, ValueError, TypeError) as exc:
            raise SlotError(f"{self.state_file}: unreadable slot state: {exc}") from None

    def _save(self, state: SlotState) -> None:
        """slots.json replaced durably: the file and then its folder are fsynced."""
        self.prefix.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.prefix, prefix=".slots-")
        os.fchmod(fd, 0o644)  # written by root (helper, ExecStartPre=, postinst), read by all
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(asdict(state), f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.state_file)
        fsync_dir(self.prefix)

    def current(self) -> str | None:
        """The release `current` points at."""
        try:
            return Path(os.readlink(self.current_link)).name
        except OSError:
            return None

    def versions(self) -> list[str]:
        """Installed releases, oldest first."""
        if not self.releases.is_dir():
            return []
        return sorted((p.name for p in self.releases.iterdir() if p.is_dir()
                       and not p.name.startswith(".") and self._complete(p)), key=version_key)

    @staticmethod
    def _complete(release: Path) -> bool:
        """A release is runnable: its venv was built to the end (or it ships no lock)."""
        return (release / COMPLETE).is_file() or not (release / LOCK).exists()

    # -- install and switch ----------------------------------------------------------------
    def install(self, verified: Verified, name: str = "bundle") -> str:
        """Unpack the bundle's .deb into releases/<version> (the running one is untouched)."""
        f = verified.manifest.file("package")
        if f is None:
            raise BundleRefused(name, "malformed", "no .deb in this bundle")
        version = verified.manifest.version
        if version in self.versions():
            raise BundleRefused(name, "older", f"release {version} is already installed")
        self.releases.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(dir=self.releases, prefix=f".{version}-"))
        try:
            deb = work / f.name
            deb.write_bytes(verified.payload[f.name])
            fields = self._deb_fields(deb, name)
            if fields.get("Package") != PACKAGE:
                raise BundleRefused(name, "malformed", f"package {fields.get('Package')!r} is "
                                                       f"not {PACKAGE}")
            if version_key(fields.get("Version", "0")) != version_key(version):
                raise BundleRefused(name, "tampered", f"the .deb is version "
                                    f"{fields.get('Version')}, the manifest says {version}")
            tree = work / "tree"
            self._run(["dpkg-deb", "-x", str(deb), str(tree)], name)
            root = tree / DEB_ROOT if (tree / DEB_ROOT).is_dir() else tree
            final = self.releases / version
            shutil.rmtree(final, ignore_errors=True)  # a venv build cut short earlier
            os.replace(root, final)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        try:
            self._venv(final, name)
        except BaseException:
            shutil.rmtree(final, ignore_errors=True)  # no half release is left
            raise
        return version

    def _venv(self, release: Path, name: str) -> None:
        """releases/<version>/venv from that release's own wheels, no index, hashes required.

        Built in place (a venv's scripts name its absolute path); `versions()` counts the
        release only once venv/.complete is written."""
        if not (release / LOCK).exists():
            return
        venv = release / "venv"
        self._run([sys.executable, "-m", "venv", str(venv)], name, "cannot make a venv", 600)
        self._run([str(venv / "bin/python"), "-m", "pip", "install", "--quiet", "--no-index",
                   "--no-cache-dir", "--disable-pip-version-check", "--find-links",
                   str(release / "wheels"), "--require-hashes", "-r", str(release / LOCK)],
                  name, "its wheels do not install", 1800)
        (release / COMPLETE).touch()

    @staticmethod
    def _run(args: list[str], name: str, problem: str = "not a .deb",
             timeout: float = 300) -> str:
        env = {**os.environ, "PIP_CONFIG_FILE": os.devnull}
        try:
            out = subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                                 check=True, env=env)
        except FileNotFoundError:
            raise SlotError(f"{args[0]} is not installed") from None
        except subprocess.TimeoutExpired:
            raise BundleRefused(name, "malformed", f"{problem}: timed out") from None
        except subprocess.CalledProcessError as exc:
            lines = (exc.stderr or exc.stdout).strip().splitlines() or ["(no output)"]
            raise BundleRefused(name, "malformed", f"{problem}: {lines[-1][:200]}") from None
        return out.stdout

    def _deb_fields(self, deb: Path, name: str) -> dict[str, str]:
        text = self._run(["dpkg-deb", "-f", str(deb), "Package", "Version"], name)
        return dict(line.split(": ", 1) for line in text.splitlines() if ": " in line)

    def _point(self, version: str) -> None:
        """Switch `current` atomically (a new link renamed over the old one)."""
        if not (self.releases / version).is_dir() or version not in self.versions():
            raise SlotError(f"release {version} is not installed under {self.releases}")
        tmp = self.prefix / f".current-{os.getpid()}"
        if tmp.is_symlink():
            tmp.unlink()
        os.symlink(Path("releases") / version, tmp)
        os.replace(tmp, self.current_link)
        fsync_dir(self.prefix)

    def adopt(self, version: str) -> None:
        """Make an installed release the good one in force (root's dpkg, first install, tests);
        the floor follows it (root installing a package is the explicit action)."""
        self._point(version)
        self._save(SlotState(good=version, floor=version))

    def adopt_package(self, version: str) -> str:
        """After dpkg installed release VERSION: make it current, unless a newer release that
        is good (or on trial) is current, so a reinstall does not undo a software update."""
        running, state = self.current(), self.state()
        if running and running in self.versions() and running in (state.good, state.trying) \
                and version_key(running) > version_key(version):
            return running
        self.adopt(version)
        return version

    def floor(self) -> str | None:
        """The lowest release this box may switch to without an explicit downgrade."""
        state = self.state()
        return state.floor or state.good

    def below_floor(self, version: str) -> str | None:
        """The floor, when `version` is older than it (else None)."""
        floor = self.floor()
        return floor if floor and version_key(version) < version_key(floor) else None

    def switch(self, version: str, expect_up: list[str] | None = None,
               downgrade_by: str | None = None) -> SlotState:
        """Put a release on trial: the trial state is written (durably) first, then `current`
        points at it; the good one is kept to return to. A release below the floor needs
        `downgrade_by` (who asked for it, by name of the version)."""
        if version not in self.versions():
            raise SlotError(f"release {version} is not installed under {self.releases}")
        state = self.state()
        floor = self.below_floor(version)
        if floor is not None and not downgrade_by:
            raise BundleRefused(f"release {version}", "floor", f"older than the software floor "
                                f"{floor}; a downgrade must name the version")
        previous = state.good or self.current()
        state = SlotState(good=previous, trying=version, previous=previous, boots=0,
                          deadline=time.time() + self.deadline_s,
                          floor=version if floor else state.floor or previous,
                          expect_up=sorted(expect_up or []),
                          downgrade_by=downgrade_by if floor else None,
                          last_rollback=state.last_rollback, rolled_back_at=state.rolled_back_at)
        self._save(state)
        self._point(version)
        return state

    def mark_good(self, version: str) -> bool:
        """The release on trial passed its software health check: good, and the floor rises."""
        state = self.state()
        if state.trying != version or self.current() != version or self.overdue():
            return False
        floor = state.floor if state.floor and version_key(state.floor) > version_key(version) \
            and not state.downgrade_by else version
        self._save(SlotState(good=version, floor=floor, last_rollback=state.last_rollback,
                             rolled_back_at=state.rolled_back_at))
        return True

    def rollback(self, reason: str) -> str | None:
        """Back to the last good release; returns it (None when there is nothing to go to)."""
        state = self.state()
        target = state.good or state.previous
        if target is None or target == self.current() and state.trying is None:
            return None
        self._point(target)
        self._save(SlotState(good=target, floor=state.floor if not state.downgrade_by else
                             target, last_rollback=f"{state.trying}: {reason}",
                             rolled_back_at=time.time()))
        return target

    # -- boot and health -------------------------------------------------------------------
    def boot(self) -> str | None:
        """At each start (ExecStartPre=): count the boot of a release on trial; roll back when
        it has used its boots or passed its deadline. Returns the rollback reason, if any."""
        state = self.state()
        if state.trying is None:
            return None
        if self.current() != state.trying and state.boots < self.max_boots \
                and state.trying in self.versions():
            self._point(state.trying)  # a switch cut short after its trial state was written
        if state.boots >= self.max_boots:
            reason = f"did not become healthy in {self.max_boots} starts"
        elif state.deadline is not None and time.time() > state.deadline:
            reason = "not healthy before its deadline"
        else:
            state.boots += 1
            self._save(state)
            return None
        self.rollback(reason)
        return reason

    def overdue(self) -> bool:
        """Whether the release on trial has passed its deadline without becoming good."""
        state = self.state()
        return state.trying is not None and state.deadline is not None and \
            time.time() > state.deadline


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new file in `folder` durable."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
