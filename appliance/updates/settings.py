"""Field-update settings: trusted keys, limits for importing a design, activation, slots."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from appliance.updates.keys import DEFAULT_KEYS_DIR


class ImportLimits(BaseModel):
    """What a staged design may cost to import (enforced in a separate worker process)."""

    model_config = ConfigDict(extra="forbid", title="Design import limits")

    max_bytes: int = Field(20 * 1024 * 1024, ge=1024, le=1 << 30, description="design file size")
    max_entities: int = Field(50_000, ge=10, le=10_000_000,
                              description="drawing entities (DXF/IFC/BTLx records) before import")
    max_components: int = Field(2000, ge=1, le=100_000, description="components after import")
    timeout_s: float = Field(60.0, gt=0, le=3600, description="wall time of the import")
    memory_mb: int = Field(2048, ge=256, le=65536, description="address space of the worker")


class UpdateSettings(BaseModel):
    """Signed field updates: who is trusted, how designs are staged and when they go live."""

    model_config = ConfigDict(extra="forbid", title="Field updates")

    keys_dir: Path = Field(DEFAULT_KEYS_DIR, description="trusted *.pub keys and `revoked`")
    keysets_dir: Path | None = Field(None, description="key lists received in-band (keys "
                                     "bundles); default: `keysets` next to the store")
    spool_dir: Path | None = Field(None, description="requests to root's updater (software "
                                   "bundles, switch, good, rollback); default: `spool` next to "
                                   "the store")
    device_id_file: Path = Field(Path("/etc/framewright/device-id"),
                                 description="this box's device id (`framewright provision`); "
                                 "a bundle made for another device is refused")
    fleet: str | None = Field(None, max_length=80, description="fleet bundles this box accepts")
    max_bundle_mb: int = Field(256, ge=1, le=4096, description="largest bundle accepted")
    import_limits: ImportLimits = Field(default_factory=ImportLimits)
    auto_activate: bool = Field(
        False, description="switch a pending design in by itself when no job is in progress "
        "(frame not started or complete, robots idle); else only when the crew accepts")
    good_after_cycles: int = Field(20, ge=1, le=100_000,
                                   description="healthy cycles before a design is marked good")
    models_dir: Path = Field(Path("/var/lib/framewright/models"),
                             description="where accepted model bundles put their GGUF files "
                             "(a search dir of models/manifest.yaml)")
    releases_prefix: Path = Field(Path("/opt/framewright"),
                                  description="software slots: <prefix>/releases/<version>")
    healthy_deadline_s: float = Field(300.0, gt=0, le=86400,
                                      description="a new release must be good within this time")
    max_boots: int = Field(3, ge=1, le=100, description="starts a new release gets to become "
                           "healthy before it is rolled back")
