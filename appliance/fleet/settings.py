"""The `fleet:` section of site.yaml: which broker, who this cell is, how often it reports."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

NAME = r"^[A-Za-z0-9_-]{1,64}$"


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid")


class BrokerTls(_S):
    """TLS to the broker with this box's (or the office's) client certificate."""

    enabled: bool = Field(True, description="TLS with a client certificate; off only on a test bench")
    ca_file: Path = Field(Path("/etc/framewright/fleet/ca.crt"),
                          description="CA that signed the broker's certificate")
    cert_file: Path = Field(Path("/etc/framewright/fleet/box.crt"),
                            description="this client's certificate (framewright provision)")
    key_file: Path = Field(Path("/etc/framewright/fleet/box.key"),
                           description="this client's private key (root-only file)")


class BrokerSettings(_S):
    """Where the MQTT broker is (Eclipse Mosquitto or any MQTT 3.1.1/5 broker)."""

    host: str = Field("localhost", min_length=1, max_length=253)
    port: int = Field(8883, ge=1, le=65535)
    keepalive_s: int = Field(30, ge=1, le=3600, description="MQTT keep-alive; the last will "
                             "('offline') is sent by the broker after 1.5 x this")
    reconnect_min_s: float = Field(1.0, gt=0, le=60)
    reconnect_max_s: float = Field(30.0, gt=0, le=3600)
    topic_prefix: str = Field("framewright", pattern=NAME)
    tls: BrokerTls = Field(default_factory=BrokerTls)


class FleetSettings(_S):
    """The fleet link of one cell (off by default: a box works alone)."""

    enabled: bool = Field(False, description="publish to and take designs from the broker")
    site: str | None = Field(None, pattern=NAME, description="site id in topics; default: "
                             "site_name with spaces as '-'")
    cell: str = Field("cell1", pattern=NAME, description="this table's id within the site")
    broker: BrokerSettings = Field(default_factory=BrokerSettings)
    tick_s: float = Field(0.5, gt=0, le=60, description="how often the queue is filled and sent")
    state_every_s: float = Field(5.0, ge=0, le=3600,
                                 description="state and plan at most this often (on change)")
    status_every_s: float = Field(30.0, gt=0, le=3600, description="status at least this often")
    metrics_every_s: float = Field(60.0, gt=0, le=86400, description="metrics this often")
    queue_telemetry_max: int = Field(5000, ge=10, le=10_000_000,
                                     description="queued telemetry messages kept while the broker "
                                     "is away (only the newest of each topic waits)")
    queue_budget_mb: int = Field(256, ge=1, le=1_000_000, description="disk the queue may use "
                                 "while the broker is away; an attention at 80 %, then the "
                                 "oldest events are compacted into one summary event")
    queue_max_age_days: float = Field(30, gt=0, le=3650, description="queued events older "
                                      "than this are compacted into one summary event")
    max_inflight: int = Field(20, ge=1, le=1000, description="QoS 1 messages awaiting PUBACK")
    accept_designs: bool = Field(True, description="take signed design bundles offered on "
                                 "designs/offered (verified like a USB stick)")


class FleetViewSettings(_S):
    """`framewright fleet`: the office's page over the broker."""

    model_config = ConfigDict(extra="forbid", title="Framewright fleet view")

    broker: BrokerSettings = Field(default_factory=BrokerSettings)
    host: str = Field("127.0.0.1", description="where the fleet page listens")
    port: int = Field(8090, ge=0, le=65535)
    client_id: str = Field("framewright-fleet-view", pattern=r"^[A-Za-z0-9_.-]{1,64}$",
                           description="stable id: the broker keeps this view's session (and "
                           "queues what it misses) while it is away")
    session_expiry_s: int = Field(7 * 86400, ge=0, le=2**32 - 1,
                                  description="how long the broker keeps the view's session")
    offline_after_s: float = Field(120.0, gt=0, description="a cell silent this long shows stale")
    events_kept: int = Field(20, ge=1, le=1000, description="last events shown per cell")
    history_file: Path = Field(Path("/var/lib/framewright/fleet.db"), description="SQLite "
                               "file: each cell's picture, events and the de-duplication ids "
                               "(kept across restarts)")
    history_kept: int = Field(2000, ge=20, le=10_000_000, description="events and message ids "
                              "kept per cell (older ones are pruned)")


def site_id(site: str | None, site_name: str) -> str:
    """The site id used in topics: configured, else the site name made topic-safe."""
    if site:
        return site
    safe = "".join(c if c.isalnum() or c in "_-" else "-" for c in site_name.strip())
    return safe.strip("-")[:64] or "site"
