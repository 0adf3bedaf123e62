"""The daemon: loop rate, HTTP, authentication, durable store, status LED, USB design updates."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from appliance.updates.settings import UpdateSettings


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid")


class HttpSettings(_S):
    """Where the crew's HTTP interface listens and who may read it."""

    host: str = Field("127.0.0.1", description="bind address; 0.0.0.0 to serve the LAN")
    port: int = Field(8080, ge=0, le=65535, description="TCP port (0 = pick a free one)")
    lan_read_only: bool = Field(
        True,
        description="read-only endpoints (/status, /state.png, ...) need no login from the LAN; "
        "writes always do; the page and its assets load for every client either way",
    )
    event_history: int = Field(200, ge=10, le=10000, description="recent events kept for SSE")
    tls: Literal["auto", "on", "off"] = Field(
        "auto", description="HTTPS: auto = on whenever the bind address is not loopback")
    tls_cert: Path | None = Field(
        None, description="the box's certificate (PEM); default /etc/framewright/tls/box.crt, "
        "else one is made next to the store on first start")
    tls_key: Path | None = Field(None, description="its private key (PEM, root-only)")
    max_body_bytes: int = Field(64 * 1024, ge=1024, le=512 * 1024 * 1024,
                                description="larger request bodies are refused before reading")
    docs: bool = Field(True, description="serve /docs (Swagger UI from the box's own copy, so it "
                       "works offline; /v1/openapi.json is always served)")


class AuthSettings(_S):
    """Where the site token and the crew PIN come from (never from the repository)."""

    token_credential: str = Field(
        "framewright-token",
        description="name of the systemd credential ($CREDENTIALS_DIRECTORY/<name>)",
        pattern=r"^[A-Za-z0-9_.-]+$",
    )
    token_file: Path | None = Field(
        None, description="root-only file holding the site token (refused if group/world readable)"
    )
    pin_credential: str = Field("framewright-pin", pattern=r"^[A-Za-z0-9_.-]+$",
                                description="systemd credential holding the crew PIN")
    pin_file: Path | None = Field(None, description="root-only file holding the crew PIN")
    max_failures: int = Field(5, ge=1, le=100, description="failed attempts per client per window")
    failure_window_s: float = Field(60.0, gt=0, le=3600, description="rate-limit window")
    lockout_s: float = Field(60.0, gt=0, le=86400, description="first lock-out after too many "
                             "failures; each further one doubles")
    max_lockout_s: float = Field(3600.0, gt=0, le=86400, description="longest lock-out")
    global_failures: int = Field(50, ge=1, le=100000,
                                 description="no longer used: lock-outs are per client only, so "
                                 "guessing addresses cannot lock every phone out (kept so that "
                                 "existing site files validate)")


class VirtualLedSettings(_S):
    """A status LED that lives only in memory (shown on /health and the status page)."""

    type: Literal["virtual"] = "virtual"


class SysfsLedSettings(_S):
    """A Linux LED class device: /sys/class/leds/<name>/{brightness,trigger}."""

    type: Literal["sysfs"] = "sysfs"
    name: str = Field(..., min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_:.+-]+$")
    root: Path = Field(Path("/sys/class/leds"), description="LED class folder (tests point elsewhere)")


LedSettings = Annotated[VirtualLedSettings | SysfsLedSettings, Field(discriminator="type")]


class UsbSettings(_S):
    """USB design updates: a DXF dropped on a stick becomes a new design version."""

    enabled: bool = Field(True, description="watch the mount folder for new DXF files")
    mount_dir: Path = Field(Path("/media/framewright"), description="where the udev rule mounts sticks")
    poll_s: float = Field(2.0, gt=0, le=600, description="how often the folder is looked at")


class RetentionSettings(_S):
    """How long the store keeps history, and how often it writes (flash wear)."""

    keep_days: float = Field(
        14.0, gt=0, le=3650, description="states, plans and events older than this are pruned; "
        "confirmations, calibrations, design versions and audit events are kept for good")
    prune_every_s: float = Field(3600.0, ge=10, le=7 * 86400, description="pruning period")
    mark_every_s: float = Field(
        5.0, ge=0, le=300, description="the cycle marker (resume point) is written at most "
        "this often; states and plans are written when they change")


class SimCrewSettings(_S):
    """The simulated crew of the embedded default: installs members and sometimes says so."""

    enabled: bool = Field(True, description="only used with the sim camera")
    install_every: int = Field(4, ge=1, le=10000, description="cycles between crew installs")
    confirm_share: float = Field(0.5, ge=0, le=1, description="share of installs confirmed")
    seed: int = Field(0, ge=0)


class ServiceSettings(_S):
    """The daemon: loop rate, HTTP, authentication, store, LED, USB design updates."""

    loop_hz: float = Field(2.0, gt=0, le=60, description="closed-loop cycles per second (at most)")
    store: Path | None = Field(
        None, description="the durable SQLite store (relative to the config file); default "
        "$STATE_DIRECTORY/framewright.db under systemd, else ~/.local/state/framewright/")
    http: HttpSettings = Field(default_factory=HttpSettings)
    auth: AuthSettings = Field(default_factory=AuthSettings)
    led: LedSettings = Field(default_factory=VirtualLedSettings)
    usb: UsbSettings = Field(default_factory=UsbSettings)
    retention: RetentionSettings = Field(default_factory=RetentionSettings)
    updates: UpdateSettings = Field(default_factory=UpdateSettings)
    sim_crew: SimCrewSettings = Field(default_factory=SimCrewSettings)
    contradict_cycles: int = Field(
        5, ge=1, le=1000,
        description="consecutive cycles perception must contradict a confirmation before it "
        "raises an attention event and perception wins",
    )
    fault_after: int = Field(3, ge=1, le=1000, description="consecutive failures before degraded")
    watchdog_s: float = Field(30.0, gt=0, le=3600, description="matches WatchdogSec= in the unit")
