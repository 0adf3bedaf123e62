"""Staging and activation of designs: verified -> imported (worker) -> checked -> pending ->
active at a safe point (crew accept, or automatically when idle) -> good after N healthy cycles.

Any stored entry can be re-activated; a refusal is an event, an attention line (LED) and a
ledger row, and nothing that is in force changes.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.design.model import Design, parse_design
from appliance.errors import BadInputError
from appliance.updates.bundle import Verified, verify, version_key
from appliance.updates.checks import design_problems
from appliance.updates.errors import BundleRefused, DowngradeRefused, UpdateError
from appliance.updates.keys import TrustStore
from appliance.updates.keysets import load_trust
from appliance.updates.ledger import Entry, Ledger
from appliance.updates.settings import UpdateSettings
from appliance.updates.slots import Slots
from appliance.updates.spool import Spool
from appliance.updates.worker import import_limited

log = logging.getLogger(__name__)

EventFn = Callable[..., None]
#: store the design as the version in force and switch the loop to it -> store version
SwitchFn = Callable[[Design, str], int]
ATTENTION_REFUSED = "update-refused"
ATTENTION_PENDING = "update-pending"


@dataclass
class Staged:
    """What `receive` did with a bundle."""

    entry: Entry
    again: bool = False  # the same bundle was staged before


class Updates:
    """The box's side of field updates for one running service."""

    def __init__(self, settings: UpdateSettings, ledger: Ledger, *, site: str,
                 event: EventFn, team: Any = None, design_settings: dict[str, Any] | None = None,
                 attention: Callable[[str, str | None], None] | None = None,
                 trust: TrustStore | None = None, keysets: Path | None = None) -> None:
        self.settings, self.ledger, self.site = settings, ledger, site
        self.keysets = settings.keysets_dir or keysets or ledger.path.parent / "keysets"
        self.spool = Spool(settings.spool_dir or ledger.path.parent / "spool")
        #: the parts up now (recorded with a software switch; they must be up again)
        self.up_parts: Callable[[], list[str]] = list
        self.event, self.team = event, team
        self.design_settings = design_settings or {}
        self.attention = attention or (lambda key, message: None)
        self._trust = trust
        self._queue: queue.Queue[tuple[int, str, str | None]] = queue.Queue()
        self._lock = threading.Lock()  # one bundle staged at a time
        self.switch: SwitchFn | None = None
        self.slots: Slots | None = None  # software releases, when the box runs from slots

    # -- trust and versions ----------------------------------------------------------------
    def trust(self) -> TrustStore:
        """The trusted keys (re-read each time, so a revocation applies at once)."""
        if self._trust is not None:
            return self._trust
        try:
            return load_trust(self.settings.keys_dir, self.keysets)
        except BadInputError as exc:
            log.error("no trusted keys: %s", exc.one_line())
            return TrustStore(source=str(self.settings.keys_dir))

    def installed(self) -> dict[str, str]:
        """kind -> the highest version staged so far (bundles not newer are refused)."""
        out = {}
        for kind in ("design", "config", "package", "keys", "model"):
            top = self.ledger.highest(kind)
            if top is not None:
                out[kind] = top
        running = self.slots.current() if self.slots is not None else None
        if running is not None and ("package" not in out or
                                    version_key(running) > version_key(out["package"])):
            out["package"] = running
        return out

    def device_id(self) -> str | None:
        """This box's provisioned device id (None before `framewright provision`)."""
        try:
            return self.settings.device_id_file.read_text(encoding="utf-8").strip() or None
        except OSError:
            return None

    def verify(self, source: Path | bytes, name: str | None = None) -> Verified:
        """Verify a bundle against this box's keys, site, fleet and device (not yet the
        version)."""
        return verify(source, self.trust(), site=self.site, fleet=self.settings.fleet,
                      device=self.device_id(),
                      max_bytes=self.settings.max_bundle_mb * 1024 * 1024, name=name)

    # -- receiving -------------------------------------------------------------------------
    def receive(self, source: Path | bytes, origin: str, name: str | None = None) -> Staged:
        """Verify and stage a bundle from `origin` ("usb:<file>", "mqtt:<topic>").

        Raises BundleRefused (after recording it and raising the event) when refused.
        """
        label = name or (source.name if isinstance(source, Path) else origin)
        try:
            verified = self.verify(source, label)
            return self.stage(verified, origin, label)
        except BundleRefused as exc:
            self.refuse(exc, origin)
            raise

    def stage(self, verified: Verified, origin: str, name: str = "bundle") -> Staged:
        """Hold a verified design bundle as pending (import in a worker, then the checks);
        a key list is put in force, a software release handed to root's updater."""
        if verified.manifest.kind == "keys":
            return self._stage_keys(verified, origin, name)
        with self._lock:
            known = self.ledger.find_bundle(verified.sha256)
            m = verified.manifest
            if known is not None:
                self.event("update", "info", f"{name}: {m.kind} version {m.version} is already "
                           f"known ({known.status})", {"entry": known.id, "origin": origin})
                return Staged(known, again=True)
            floor = self.installed().get(m.kind)
            if floor is not None and version_key(m.version) <= version_key(floor):
                raise BundleRefused(name, "older", f"{m.kind} version {m.version} is not newer "
                                                   f"than the installed {floor}")
            if m.kind == "package":
                return self._stage_package(verified, origin, name)
            if m.kind == "model":
                return self._stage_model(verified, origin, name)
            if m.kind != "design":
                raise BundleRefused(name, "malformed", f"{m.kind} bundles are not applied by "
                                    "this version of the box")
            design = self._import(verified, name)
            entry = self.ledger.add("design", m.version, origin, verified.sha256, "pending",
                                    frame_id=design.frame_id, design=design.model_dump(mode="json"),
                                    note=m.note or None)
        if m.file("config") is not None:
            self.event("update", "attention", f"{name}: the site configuration in it is not "
                       "applied by this box (only the design is staged); change site.yaml with "
                       "`framewright provision`", {"entry": entry.id})
        self.attention(ATTENTION_REFUSED, None)
        self.attention(ATTENTION_PENDING, f"design version {m.version} ({design.frame_id}) from "
                       f"{origin} waits for the crew to accept it")
        self.event("update", "info", f"{name}: design version {m.version} ({design.frame_id}, "
                   f"{len(design.components)} components) staged, waiting for acceptance",
                   {"entry": entry.id, "version": m.version, "origin": origin})
        return Staged(entry)

    def _stage_keys(self, verified: Verified, origin: str, name: str) -> Staged:
        """A key list signed by a root key: kept, in force at once (the next bundle checked
        uses it), listed in the ledger."""
        from appliance.updates import keysets

        with self._lock:
            m = verified.manifest
            known = self.ledger.find_bundle(verified.sha256)
            if known is not None:
                return Staged(known, again=True)
            floor = self.trust().keys_version
            if floor is not None and version_key(m.version) <= version_key(floor):
                raise BundleRefused(name, "older", f"key list version {m.version} is not newer "
                                                   f"than the one in force ({floor})")
            found = keysets.read_key_list(verified, name)
            keysets.keep(self.keysets, verified, verified.raw)
            if self.slots is not None:  # root keeps its own copy (spool.py)
                self.spool.install(verified.raw, verified.sha256)
            entry = self.ledger.add("keys", m.version, origin, verified.sha256, "active",
                                    note=keysets.describe(found))
        self.event("update", "info", f"{name}: key list version {m.version} in force: "
                   f"{keysets.describe(found)}", {"entry": entry.id, "origin": origin})
        return Staged(entry)

    def _stage_package(self, verified: Verified, origin: str, name: str) -> Staged:
        """Hand a software release to root (the spool) to unpack; held as pending."""
        if self.slots is None:
            raise BundleRefused(name, "malformed", "this box does not run from software slots")
        m = verified.manifest
        floor = self.slots.below_floor(m.version)
        if floor is not None:
            raise BundleRefused(name, "floor", f"software {m.version} is older than the floor "
                                               f"{floor}")
        self.spool.install(verified.raw, verified.sha256)
        entry = self.ledger.add("package", m.version, origin, verified.sha256, "pending",
                                frame_id=None, note=m.note or None)
        self.attention(ATTENTION_PENDING, f"software {m.version} from {origin} waits for the "
                       "crew to accept it (the service restarts into it)")
        self.event("update", "info", f"{name}: software {m.version} handed to the updater "
                   "for its slot, waiting for acceptance", {"entry": entry.id,
                                                             "version": m.version})
        return Staged(entry)

    def _stage_model(self, verified: Verified, origin: str, name: str) -> Staged:
        """Write a model (and its projector) beside the models folder; pending until accepted."""
        from appliance.agents.models import stage_files

        m = verified.manifest
        try:
            stage_files(self.settings.models_dir, verified.sha256,
                        [(f.name, f.sha256, verified.payload[f.name]) for f in m.files])
        except OSError as exc:
            raise BundleRefused(name, "unreadable", f"cannot stage the model in "
                                f"{self.settings.models_dir}: {exc.strerror or exc}") from None
        entry = self.ledger.add("model", m.version, origin, verified.sha256, "pending",
                                frame_id=None, note=m.note or None)
        self.attention(ATTENTION_PENDING, f"model {m.files[0].name} version {m.version} from "
                       f"{origin} waits for the crew to accept it")
        self.event("update", "info", f"{name}: model {m.files[0].name} version {m.version} "
                   "staged, waiting for acceptance", {"entry": entry.id, "version": m.version})
        return Staged(entry)

    def _activate_model(self, entry: Entry, who: str) -> Entry | None:
        from appliance.agents.models import deliver_staged

        try:
            name = deliver_staged(self.settings.models_dir, entry.bundle_sha256)
        except (OSError, BadInputError) as exc:
            self.event("update", "attention", f"model version {entry.version} could not be "
                       f"put in place: {exc}", {"entry": entry.id})
            return None
        self.ledger.activate(entry.id, None, who)
        self._pending_attention()
        self.event("update", "info", f"model {name} version {entry.version} in "
                   f"{self.settings.models_dir}, accepted by {who}", {"entry": entry.id})
        return self.ledger.get(entry.id)

    def _import(self, verified: Verified, name: str) -> Design:
        f = verified.manifest.file("design")
        assert f is not None
        suffix = Path(f.name).suffix.lower()
        data = import_limited(verified.payload[f.name], suffix, f"{name}:{f.name}",
                              self.settings.import_limits, self.design_settings)
        try:
            design = parse_design(data, f"{name}:{f.name}")
        except BadInputError as exc:
            raise BundleRefused(name, "import", exc.one_line()) from None
        problems = design_problems(design, self.team)
        if problems:
            raise BundleRefused(name, "check", "; ".join(problems))
        return design

    def refuse(self, exc: BundleRefused, origin: str) -> None:
        """Record a refusal: a ledger row, an event and an attention line (LED)."""
        line = exc.one_line()
        self.ledger.add("unknown", "", origin, "", "refused", problem=line)
        self.attention(ATTENTION_REFUSED, line)
        self.event("update", "attention", line, {"reason": exc.reason, "origin": origin})

    # -- activation (requests from any thread, applied on the loop thread) -----------------
    def accept(self, entry_id: int, who: str, downgrade: str | None = None) -> Entry:
        """Queue an entry for activation at the next safe point (crew accept or re-activate).
        Software older than the floor needs `downgrade` naming its version (audited)."""
        entry = self.ledger.get(entry_id)
        if entry is None or entry.kind not in ("design", "package", "model"):
            raise BadInputError("update", f"no design, software or model entry {entry_id}")
        if entry.status not in ("pending", "inactive", "active"):
            raise BadInputError("update", f"entry {entry_id} is {entry.status}; it cannot be "
                                          "activated")
        if entry.kind == "package":
            self._check_software(entry, downgrade)
        self._queue.put((entry_id, who, downgrade))
        return entry

    def _check_software(self, entry: Entry, downgrade: str | None) -> None:
        if self.slots is None:
            raise BadInputError("update", "this box does not run from software slots")
        if entry.version not in self.slots.versions():
            raise BadInputError("update", f"software {entry.version} is not unpacked yet (or "
                                          "the updater refused it: see its outcomes)")
        floor = self.slots.below_floor(entry.version)
        if floor is not None and downgrade != entry.version:
            raise DowngradeRefused("update", f"software {entry.version} is older than the "
                                   f"floor {floor}; a downgrade must name the version")

    def decline(self, entry_id: int, who: str) -> Entry:
        """The crew turns a pending design down; it stays listed as refused."""
        entry = self.ledger.get(entry_id)
        if entry is None or entry.status != "pending":
            raise BadInputError("update", f"no pending entry {entry_id}")
        self.ledger.set_status(entry_id, "refused", f"declined by {who}")
        self._pending_attention()
        self.event("update", "info", f"design version {entry.version} declined by {who}",
                   {"entry": entry_id})
        return entry

    def rollback(self, who: str) -> Entry:
        """Queue the design in force before the current one."""
        active = self.ledger.active()
        earlier = [e for e in self.ledger.entries() if e.status == "inactive" and e.kind == "design"
                   and e.activated_at is not None
                   and (active is None or (e.activated_at or 0) < (active.activated_at or 0))]
        if not earlier:
            raise BadInputError("update", "no earlier design to roll back to")
        target = max(earlier, key=lambda e: e.activated_at or 0)
        return self.accept(target.id, f"{who} (rollback)")

    def safe_point(self, idle: bool) -> Entry | None:
        """Between cycles: apply one queued activation, or auto-activate when idle."""
        try:
            entry_id, who, downgrade = self._queue.get_nowait()
        except queue.Empty:
            pending = self.ledger.by_status("pending")
            if not (self.settings.auto_activate and idle and pending):
                return None
            entry_id, who, downgrade = pending[-1].id, "auto (no job in progress)", None
        entry = self.ledger.get(entry_id)
        if entry is not None and entry.kind == "package":
            return self._activate_package(entry, who, downgrade)
        return self._activate(entry_id, who)

    def _activate(self, entry_id: int, who: str) -> Entry | None:
        entry = self.ledger.get(entry_id)
        if entry is not None and entry.kind == "model":
            return self._activate_model(entry, who)
        data = self.ledger.design(entry_id)
        if entry is None or data is None or self.switch is None:
            return None
        design = parse_design(data, f"update entry {entry_id}")
        try:
            version = self.switch(design, f"update:{entry_id}:{entry.origin}")
        except (BadInputError, UpdateError, OSError) as exc:
            self.event("update", "attention", f"design version {entry.version} could not be "
                       f"switched in: {exc}", {"entry": entry_id})
            return None
        self.ledger.activate(entry_id, version, who)
        for older in self.ledger.by_status("pending"):
            if version_key(older.version or "0") <= version_key(entry.version or "0"):
                self.ledger.set_status(older.id, "inactive")
        self._pending_attention()
        self.event("update", "info", f"design version {entry.version or entry.origin} "
                   f"({entry.frame_id}) active, accepted by {who}",
                   {"entry": entry_id, "design_version": version, "who": who})
        return self.ledger.get(entry_id)

    def _activate_package(self, entry: Entry, who: str, downgrade: str | None) -> Entry | None:
        """Ask root to put the release on trial (root restarts the service into it)."""
        if self.slots is None:
            return None
        self.spool.request("switch", entry.version, who=who, expect_up=self.up_parts(),
                           downgrade=downgrade)
        self.ledger.activate(entry.id, None, who + (f" (downgrade to {downgrade})"
                                                    if downgrade else ""))
        self._pending_attention()
        self.event("update", "attention" if downgrade else "info",
                   f"software {entry.version} accepted by {who}"
                   f"{' as a downgrade below the floor' if downgrade else ''}: the updater "
                   f"restarts into it (rolled back unless healthy within "
                   f"{self.slots.deadline_s:g} s)", {"entry": entry.id, "who": who})
        return self.ledger.get(entry.id)

    def software_good(self, version: str) -> None:
        """Root marked the release in force good: its ledger entry says so too."""
        active = self.ledger.active("package")
        if active is not None and active.version == version and active.good_at is None:
            self.ledger.mark_good(active.id)
            self.event("update", "info", f"software {version} marked good by root's updater",
                       {"entry": active.id})

    def _pending_attention(self) -> None:
        pending = self.ledger.by_status("pending", None)
        if pending:
            p = pending[-1]
            self.attention(ATTENTION_PENDING, f"design version {p.version} ({p.frame_id}) "
                           "waits for the crew to accept it")
        else:
            self.attention(ATTENTION_PENDING, None)

    def after_cycle(self, healthy: bool) -> None:
        """Count healthy cycles of the design in force; mark it good after N."""
        active = self.ledger.active()
        if active is None or active.good_at is not None or not healthy:
            return
        if self.ledger.healthy_cycle(active.id, self.settings.good_after_cycles):
            self.event("update", "info", f"design version {active.version or active.origin} "
                       f"marked good after {self.settings.good_after_cycles} healthy cycles",
                       {"entry": active.id})

    def adopt(self, design_version: int, design: Design, source: str) -> None:
        """Make sure the design in force at start has an entry (the configured one, say)."""
        active = self.ledger.active()
        if active is not None and active.design_version == design_version:
            return
        entry = self.ledger.add("design", "", source, "", "pending", frame_id=design.frame_id,
                                design=design.model_dump(mode="json"))
        self.ledger.activate(entry.id, design_version, "start-up")

    def listing(self) -> dict[str, Any]:
        """Pending, active, good, inactive and refused entries for the page and the API."""
        entries = [e.as_dict() for e in self.ledger.entries()]
        return {"entries": entries, "auto_activate": self.settings.auto_activate,
                "good_after_cycles": self.settings.good_after_cycles,
                "queued": self._queue.qsize()}
