"""A real Mosquitto on loopback for the fleet tests: TLS, client certificates, the shipped ACL."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from appliance.fleet.broker import OFFICE_USER, acl_text, mosquitto_conf
from appliance.fleet.certs import box_user, issue, make_ca
from appliance.fleet.settings import BrokerSettings, BrokerTls

MOSQUITTO = shutil.which("mosquitto") or "/usr/sbin/mosquitto"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Broker:
    """One mosquitto process with its certificates; stop() and start() make an outage."""

    root: Path
    cells: list[tuple[str, str]]
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen[bytes] | None = None

    def __post_init__(self) -> None:
        self.ca = self.root / "ca"
        make_ca(self.ca)
        issue(self.ca, "localhost", self.root / "broker", "broker", ("localhost", "127.0.0.1"))
        issue(self.ca, OFFICE_USER, self.root / "office", "office")
        for site, cell in self.cells:
            issue(self.ca, box_user(site, cell), self.cell_dir(site, cell), "box")
        acl = self.root / "acl"
        acl.write_text(acl_text(self.cells) + "\n")
        (self.root / "mosquitto.conf").write_text(
            mosquitto_conf(self.port, self.root / "broker", acl, persistence_dir=self.root,
                           user="root" if os.geteuid() == 0 else None))
        (self.root / "broker" / "ca.crt").write_bytes((self.ca / "ca.crt").read_bytes())

    def cell_dir(self, site: str, cell: str) -> Path:
        return self.root / "cells" / f"{site}.{cell}"

    def settings(self, who: str = "office") -> BrokerSettings:
        """Broker settings for the office or for a cell given as 'site.cell'."""
        folder = self.root / "office" if who == "office" else self.root / "cells" / who
        stem = "office" if who == "office" else "box"
        return BrokerSettings(host="127.0.0.1", port=self.port, keepalive_s=5,
                              reconnect_min_s=1, reconnect_max_s=2,
                              tls=BrokerTls(ca_file=folder / "ca.crt",
                                            cert_file=folder / f"{stem}.crt",
                                            key_file=folder / f"{stem}.key"))

    def start(self) -> None:
        log = open(self.root / "mosquitto.log", "ab")  # noqa: SIM115
        self.proc = subprocess.Popen([MOSQUITTO, "-c", str(self.root / "mosquitto.conf")],
                                     stdout=log, stderr=log)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                if self.proc.poll() is not None:
                    raise RuntimeError((self.root / "mosquitto.log").read_text()) from None
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not listen")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)
        self.proc = None
