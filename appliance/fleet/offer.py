"""The office offers a signed design bundle to one cell (retained, so an offline cell gets it
when it next connects; the cell verifies it exactly as it verifies a USB stick)."""

from __future__ import annotations

import secrets
from pathlib import Path

from appliance.fleet.errors import FleetError, FleetInputError
from appliance.fleet.link import MqttLink
from appliance.fleet.settings import FleetViewSettings
from appliance.fleet.topics import OFFERED, CellTopics

MAX_BYTES = 64 * 1024 * 1024


def offer_bundle(settings: FleetViewSettings, bundle: Path, site: str, cell: str,
                 timeout_s: float = 10.0) -> str:
    """Publish ``bundle`` to the cell's designs/offered topic; returns the topic."""
    try:
        data = bundle.read_bytes()
    except OSError as exc:
        raise FleetInputError(bundle, f"cannot read: {exc.strerror or exc}") from None
    if not data or len(data) > MAX_BYTES:
        raise FleetInputError(bundle, f"{len(data)} bytes: not a design bundle")
    topic = CellTopics(settings.broker.topic_prefix, site, cell).of(OFFERED)
    link = MqttLink(settings.broker, f"framewright-office-{secrets.token_hex(3)}")
    link.start()
    try:
        link.wait_connected(timeout_s)
        info = link.client.publish(topic, data, qos=1, retain=True)
        info.wait_for_publish(timeout_s)
        if not info.is_published():
            raise FleetError(f"the broker did not acknowledge the offer within {timeout_s:g} s")
    finally:
        link.stop()
    return topic
