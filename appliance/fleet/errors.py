"""Errors of the fleet link: one root, split by phase."""

from __future__ import annotations

from appliance.errors import BadInputError, FramewrightError


class FleetError(FramewrightError):
    """The fleet link or the fleet view failed."""


class BrokerUnreachableError(FleetError, ConnectionError):
    """The MQTT broker did not accept the connection in time."""

    def __init__(self, host: str, port: int, reason: str) -> None:
        self.host, self.port, self.reason = host, port, reason
        super().__init__(f"MQTT broker {host}:{port} unreachable: {reason}")


class FleetInputError(BadInputError):
    """A fleet file (certificate, key, bundle, configuration) is unusable."""
