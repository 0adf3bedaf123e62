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
        if slots is not None:
            software_health(slots, healthy, loop.event, updates.restart)

    return UpdateHooks(updates, between, after_cycle, poll, safe_point)


def running_slots(settings: Any) -> Slots | None:
    """The software slots, when this box runs its release from <prefix>/current."""
    slots = Slots(settings.releases_prefix, settings.max_boots, settings.healthy_deadline_s,
                  settings.good_after_cycles)
    return slots if slots.current_link.is_symlink() else None


def software_health(slots: Slots, healthy: bool, event: Callable[..., None],
                    restart: Callable[[str], None]) -> None:
    """A release on trial: good after N healthy cycles, rolled back when overdue."""
    if slots.overdue():
        state = slots.state()
        target = slots.rollback(f"not healthy within {slots.deadline_s:g} s")
        event("update", "attention", f"software {state.trying} rolled back to {target}: not "
              f"healthy within {slots.deadline_s:g} s")
        if target is not None:
            restart(target)
    elif healthy and slots.healthy_cycle():
        event("update", "info", f"software {slots.current()} marked good after "
              f"{slots.good_after_cycles} healthy cycles")
