"""Field updates inside the running service: the ledger next to the store, the USB transport,
activation at the loop's safe points and healthy-cycle counting."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.design.model import Design
from appliance.updates.ledger import Ledger
from appliance.updates.slots import Slots
from appliance.updates.spool import Spool
from appliance.updates.staging import Updates


@dataclass
class UpdateHooks:
    """What the runner calls: between cycles (safe point) and after each cycle."""

    updates: Updates
    between: Callable[[], None]
    after_cycle: Callable[[], None]
    #: `between` in two: the USB look (slow; the runner runs it in its worker thread) and the
    #: safe point (activation; on the loop thread)
    poll: Callable[[], Any] | None = None
    safe_point: Callable[[], None] | None = None

    def then(self, other: Callable[[], None] | None) -> Callable[[], None]:
        """after_cycle followed by another per-cycle callback."""
        def both() -> None:
            self.after_cycle()
            if other is not None:
                other()
        return both


def job_idle(loop: Any) -> bool:
    """No job in progress: the frame not started or complete, and every robot idle."""
    with loop.lock:
        started = bool(loop.installed)
        done = loop.done
    return (not started or done) and loop._robots_idle()


def attach(config: Any, base: Path, build: Callable[[Any, Design, Path], Any],
           loop: Any, bind: Callable[[Any], None] | None = None) -> UpdateHooks:
    """Field updates for a running loop (`build` makes the stages of a design version)."""
    settings = config.service.updates

    def attention(key: str, message: str | None) -> None:
        if message is None:
            loop.health.clear_attention(key)
        else:
            loop.health.raise_attention(key, message)
        loop.led.show(loop.health.led_pattern())

    updates = Updates(settings, Ledger(loop.store.path), site=config.site_name, event=loop.event,
                      team=config.team, design_settings=config.design_import.model_dump(mode="json"),
                      attention=attention)

    def switch(design: Design, source: str) -> int:
        services = build(config, design, base)
        version = loop.store.add_design(design.model_dump(mode="json"), source)
        loop.switch_design(services, version)
        if bind is not None:
            bind(loop)
        return version

    updates.switch = switch
    slots = running_slots(settings)
    updates.slots = slots
    updates.up_parts = lambda: up_parts(loop.health)
    trial = SoftwareTrial(slots, updates.spool, loop.event, updates.software_good) \
        if slots is not None else None
    if slots is not None:
        record_rollback(updates, slots)
    updates.adopt(loop.design_version, loop.services.design, str(config.design))
    pending = updates.ledger.by_status("pending")
    if pending:
        attention("update-pending", f"design version {pending[-1].version} "
                  f"({pending[-1].frame_id}) waits for the crew to accept it")
    watcher = None
    if config.service.usb.enabled:
        from appliance.service.usb import BundleWatcher

        watcher = BundleWatcher(config.service.usb.mount_dir, config.service.usb.poll_s, updates,
                                loop.event)

    def poll() -> None:
        if watcher is not None:
            watcher.poll()

    def safe_point() -> None:
        updates.safe_point(idle=job_idle(loop))

    def between() -> None:
        poll()
        safe_point()

    def after_cycle() -> None:
        healthy = loop.health.overall() == "ok"
        updates.after_cycle(healthy=healthy)
        if trial is not None:
            trial.after_cycle(loop.health)

    return UpdateHooks(updates, between, after_cycle, poll, safe_point)


def running_slots(settings: Any) -> Slots | None:
    """The software slots, when this box runs its release from <prefix>/current."""
    slots = Slots(settings.releases_prefix, settings.max_boots, settings.healthy_deadline_s,
                  settings.good_after_cycles)
    return slots if slots.current_link.is_symlink() else None


class SoftwareTrial:
    """The running release judged on software health alone: the loop ran N cycles and the
    parts that were up before the switch (slots.json `expect_up`: camera, cobots, ...) are up
    again. Design attention (a pending design, a refused bundle) does not count against it.
    The verdict goes to root through the spool; root marks good or rolls back."""

    def __init__(self, slots: Slots, spool: Spool, event: Callable[..., None],
                 on_good: Callable[[str], None] = lambda version: None) -> None:
        self.slots, self.spool, self.event, self.on_good = slots, spool, event, on_good
        self.cycles = 0
        self.asked = False
        self.done = False
        state = slots.state()
        self.version = state.trying if state.trying == slots.current() else None
        self.expect_up = list(state.expect_up or [])

    def after_cycle(self, health: Any) -> None:
        """One loop cycle ran; `health` is the loop's Health."""
        if self.version is None or self.done:
            return
        if self.asked:  # waiting for root: once it has marked the release good, say so
            if self.slots.state().good == self.version:
                self.done = True
                self.on_good(self.version)
            return
        if self.slots.overdue():
            self.asked = True
            reason = f"not healthy within {self.slots.deadline_s:g} s"
            self.spool.request("rollback", self.version, reason=reason)
            self.event("update", "attention", f"software {self.version}: {reason}; asked "
                       "for a rollback")
            return
        missing = software_problems(health, self.expect_up)
        if missing:
            self.cycles = 0
            return
        self.cycles += 1
        if self.cycles >= self.slots.good_after_cycles:
            self.asked = True
            self.spool.request("good", self.version)
            self.event("update", "info", f"software {self.version} healthy for "
                       f"{self.cycles} cycles: asked root to mark it good")


def software_problems(health: Any, expect_up: list[str]) -> list[str]:
    """What keeps the running release from being good: a critical part down, or a part that
    was up before the switch not up now (attention lines do not count)."""
    from appliance.service.health import CRITICAL

    parts = health.parts
    down = [n for n, p in parts.items() if n in CRITICAL and p.status == "down"]
    lost = [n for n in expect_up if n not in parts or parts[n].status not in ("ok", "degraded")]
    return down + [n for n in lost if n not in down]


def up_parts(health: Any) -> list[str]:
    """The parts that are up now (recorded at a switch, expected up again after it)."""
    return sorted(n for n, p in health.parts.items() if p.status == "ok")


def record_rollback(updates: Updates, slots: Slots) -> None:
    """A rollback root made (boot counter, deadline, OnFailure=) goes into the ledger once."""
    state = slots.state()
    if not state.last_rollback or state.rolled_back_at is None:
        return
    key = f"rollback:{state.rolled_back_at}"
    if updates.ledger.seen(key) is not None:
        return
    version, _, reason = state.last_rollback.partition(": ")
    tried = None
    for entry in updates.ledger.entries():
        if entry.kind == "package" and entry.version == version and entry.status == "active":
            tried = entry
            updates.ledger.set_status(entry.id, "refused", f"rolled back: {reason}")
        elif entry.kind == "package" and entry.version == state.good and \
                entry.status == "inactive":
            updates.ledger.activate(entry.id, None, "rollback")
    if tried is None:  # not accepted through the ledger (a switch made by root by hand)
        updates.ledger.add("package", version, "rollback", "", "refused",
                           problem=f"rolled back: {reason}")
    updates.ledger.remember(key, "recorded")
    updates.event("update", "attention", f"software {version} was rolled back to "
                  f"{state.good}: {reason}")
