"""Mosquitto configuration for the fleet: the ACL that lets each box write only its own topics
(the broker's TLS listener is the shipped drop-in, image-build/mosquitto/framewright.conf)."""

from __future__ import annotations

from appliance.fleet.certs import box_user
from appliance.fleet.topics import CELL_TOPICS, LINK, OFFERED

#: the fleet page (reads every cell, clears offers)
OFFICE_USER = "office"
#: `framewright fleet offer` (its own client id, so an offer never takes over the page's session)
OFFER_USER = "office-offer"


def acl_text(cells: list[tuple[str, str]], prefix: str = "framewright",
             office: str = OFFICE_USER, offer: str = OFFER_USER) -> str:
    """The mosquitto ACL file: the office reads all and offers designs; a cell writes only its
    own topics, reads its own offers and clears them once answered."""
    lines = ["# Framewright fleet ACL (mosquitto acl_file); user = client certificate CN",
             f"user {office}", f"topic read {prefix}/#",
             f"topic write {prefix}/+/+/{OFFERED}", "",
             f"user {offer}", f"topic write {prefix}/+/+/{OFFERED}", ""]
    for site, cell in cells:
        root = f"{prefix}/{site}/{cell}"
        lines += [f"user {box_user(site, cell)}"]
        lines += [f"topic write {root}/{name}" for name in (*CELL_TOPICS, LINK)]
        lines += [f"topic readwrite {root}/{OFFERED}", ""]
    return "\n".join(lines)
