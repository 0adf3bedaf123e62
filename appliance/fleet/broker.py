"""Mosquitto configuration for the fleet: a TLS listener that takes the client certificate's
common name as the user, and an ACL that lets each box write only its own topics."""

from __future__ import annotations

from pathlib import Path

from appliance.fleet.certs import box_user

OFFICE_USER = "office"


def acl_text(cells: list[tuple[str, str]], prefix: str = "framewright",
             office: str = OFFICE_USER) -> str:
    """The mosquitto ACL file: the office reads all and offers designs; a cell writes only its
    own topics and reads only its own offers."""
    lines = ["# Framewright fleet ACL (mosquitto acl_file); user = client certificate CN",
             f"user {office}", f"topic read {prefix}/#",
             f"topic write {prefix}/+/+/designs/offered", ""]
    for site, cell in cells:
        root = f"{prefix}/{site}/{cell}"
        lines += [f"user {box_user(site, cell)}"]
        lines += [f"topic write {root}/{name}"
                  for name in ("status", "state", "events", "plan", "metrics")]
        lines += [f"topic read {root}/designs/offered", ""]
    return "\n".join(lines)


def mosquitto_conf(port: int, certs_dir: Path, acl_file: Path, bind: str = "127.0.0.1",
                   persistence_dir: Path | None = None, user: str | None = None) -> str:
    """A mosquitto.conf for one TLS listener with client certificates and the ACL."""
    lines = [f"user {user}"] if user else []
    lines += [f"listener {port} {bind}", "allow_anonymous false",
             f"cafile {certs_dir / 'ca.crt'}", f"certfile {certs_dir / 'broker.crt'}",
             f"keyfile {certs_dir / 'broker.key'}", "require_certificate true",
             "use_identity_as_username true", f"acl_file {acl_file}"]
    if persistence_dir is not None:
        lines += ["persistence true", f"persistence_location {persistence_dir}/"]
    return "\n".join(lines) + "\n"
