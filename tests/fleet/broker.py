"""A real Mosquitto on loopback for the fleet tests, configured as a site would configure it:
Debian's own /etc/mosquitto/mosquitto.conf with the shipped drop-in
image-build/mosquitto/framewright.conf in its conf.d, every path moved into a temp folder."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from appliance.fleet.broker import OFFER_USER, OFFICE_USER, acl_text
from appliance.fleet.certs import box_user, issue, make_ca
from appliance.fleet.settings import BrokerSettings, BrokerTls

MOSQUITTO = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
DEBIAN_CONF = Path("/etc/mosquitto/mosquitto.conf")
REPO = Path(__file__).resolve().parents[2]
DROP_IN = REPO / "image-build/mosquitto/framewright.conf"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def debian_layout(root: Path, port: int, fleet_dir: Path) -> Path:
    """Debian's main config and the shipped drop-in under ``root``; returns the main file.

    Only paths change (and the port, bound to loopback); running as root the broker keeps
    root's rights (Debian's service drops to the mosquitto user, which owns its files)."""
    main = DEBIAN_CONF.read_text()
    if "include_dir /etc/mosquitto/conf.d" not in main:
        raise RuntimeError(f"{DEBIAN_CONF} is not Debian's default (no include_dir conf.d)")
    main = main.replace("/etc/mosquitto/conf.d", str(root / "conf.d"))
    main = main.replace("/run/mosquitto/", f"{root}/").replace("/var/lib/mosquitto/", f"{root}/")
    main = main.replace("/var/log/mosquitto/", f"{root}/")
    if os.geteuid() == 0:
        main += "\nuser root\n"
    drop_in = DROP_IN.read_text().replace("/etc/mosquitto/fleet", str(fleet_dir))
    drop_in, n = re.subn(r"^listener 8883$", f"listener {port} 127.0.0.1", drop_in, flags=re.M)
    assert n == 1, "the shipped drop-in has no 'listener 8883'"
    (root / "conf.d").mkdir(parents=True, exist_ok=True)
    (root / "conf.d" / "framewright.conf").write_text(drop_in)
    (root / "mosquitto.conf").write_text(main)
    return root / "mosquitto.conf"


@dataclass
class Broker:
    """One mosquitto process with its certificates; stop() and start() make an outage."""

    root: Path
    cells: list[tuple[str, str]]
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen[bytes] | None = None

    def __post_init__(self) -> None:
        self.ca = self.root / "ca"
        self.fleet = self.root / "fleet"  # what /etc/mosquitto/fleet holds on a site
        make_ca(self.ca)
        issue(self.ca, "localhost", self.fleet, "broker", ("localhost", "127.0.0.1"))
        issue(self.ca, OFFICE_USER, self.root / "office", "office")
        issue(self.ca, OFFER_USER, self.root / "office", "offer")
        for site, cell in self.cells:
            issue(self.ca, box_user(site, cell), self.cell_dir(site, cell), "box")
        self.write_acl(self.cells)
        self.conf = debian_layout(self.root / "etc", self.port, self.fleet)

    def write_acl(self, cells: list[tuple[str, str]], drop: str = "") -> None:
        """The generated ACL (``drop``: a line to leave out, to make the broker refuse)."""
        text = acl_text(cells)
        if drop:
            text = "\n".join(ln for ln in text.splitlines() if ln != drop)
        (self.fleet / "acl").write_text(text + "\n")

    def cell_dir(self, site: str, cell: str) -> Path:
        return self.root / "cells" / f"{site}.{cell}"

    def settings(self, who: str = "office") -> BrokerSettings:
        """Broker settings for the office ('office', 'offer') or a cell given as 'site.cell'."""
        folder = self.root / "office" if who in ("office", "offer") else self.root / "cells" / who
        stem = who if who in ("office", "offer") else "box"
        return BrokerSettings(host="127.0.0.1", port=self.port, keepalive_s=5,
                              reconnect_min_s=1, reconnect_max_s=2,
                              tls=BrokerTls(ca_file=folder / "ca.crt",
                                            cert_file=folder / f"{stem}.crt",
                                            key_file=folder / f"{stem}.key"))

    @property
    def log(self) -> Path:
        return self.conf.parent / "mosquitto.log"

    def start(self) -> None:
        out = open(self.root / "mosquitto.stderr", "ab")  # noqa: SIM115
        self.proc = subprocess.Popen([MOSQUITTO, "-c", str(self.conf)], stdout=out, stderr=out)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                if self.proc.poll() is not None:
                    raise RuntimeError(self.output()) from None
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not listen")

    def output(self) -> str:
        """What mosquitto printed and logged."""
        parts = [p.read_text(errors="replace") for p in (self.root / "mosquitto.stderr", self.log)
                 if p.exists()]
        return "\n".join(parts)

    def reload(self) -> None:
        """SIGHUP: mosquitto reads its ACL again."""
        assert self.proc is not None
        mark = self.log.stat().st_size if self.log.exists() else 0
        os.kill(self.proc.pid, signal.SIGHUP)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if self.log.exists() and "Reloading config" in self.log.read_text()[mark:]:
                return
            time.sleep(0.02)
        raise RuntimeError("mosquitto did not reload")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)
        self.proc = None
