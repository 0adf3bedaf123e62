"""The office offers a signed design bundle to cells (retained, so an offline cell gets it when
it next connects; the cell verifies it exactly as it verifies a USB stick, answers with an
event and clears its retained offer; an offer nobody answers expires on the broker)."""

from __future__ import annotations

from pathlib import Path

from appliance.fleet.errors import FleetError, FleetInputError
from appliance.fleet.link import MqttLink
from appliance.fleet.settings import BrokerSettings, FleetViewSettings
from appliance.fleet.topics import OFFERED, CellTopics

MAX_BYTES = 64 * 1024 * 1024
#: an offer not taken within this is removed by the broker (MQTT 5 message expiry)
EXPIRY_S = 7 * 86400


def offer_broker(settings: FleetViewSettings) -> BrokerSettings:
    """The page's broker settings with the offer identity (offer.crt beside office.crt): the
    broker takes the certificate's name as the client id, so the page's own certificate would
    take over the page's session."""
    broker = settings.broker.model_copy(deep=True)
    folder = broker.tls.cert_file.parent
    broker.tls.cert_file, broker.tls.key_file = folder / "offer.crt", folder / "offer.key"
    return broker


def offer_bundle(settings: FleetViewSettings, bundle: Path, cells: list[tuple[str, str]],
                 timeout_s: float = 10.0, expiry_s: int = EXPIRY_S) -> list[str]:
    """Publish ``bundle`` to each cell's designs/offered topic; returns the topics."""
    try:
        data = bundle.read_bytes()
    except OSError as exc:
        raise FleetInputError(bundle, f"cannot read: {exc.strerror or exc}") from None
    if not data or len(data) > MAX_BYTES:
        raise FleetInputError(bundle, f"{len(data)} bytes: not a design bundle")
    from paho.mqtt.packettypes import PacketTypes
    from paho.mqtt.properties import Properties

    props = Properties(PacketTypes.PUBLISH)
    props.MessageExpiryInterval = expiry_s
    topics = [CellTopics(settings.broker.topic_prefix, s, c).of(OFFERED) for s, c in cells]
    link = MqttLink(offer_broker(settings), "framewright-office-offer")
    link.start()
    try:
        link.wait_connected(timeout_s)
        for topic in topics:
            info = link.client.publish(topic, data, qos=1, retain=True, properties=props)
            info.wait_for_publish(timeout_s)
            if not info.is_published():
                raise FleetError(f"the broker did not acknowledge the offer on {topic} within "
                                 f"{timeout_s:g} s")
    finally:
        link.stop()
    return topics
