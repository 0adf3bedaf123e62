"""`framewright run`: store, design in force, stages, HTTP server thread, signals, shutdown."""

from __future__ import annotations

import logging
import os
import secrets
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.design.model import Design, parse_design
from appliance.errors import BadInputError, FramewrightError
from appliance.service.app import AppServices, create_app
from appliance.service.auth import Authenticator, load_secret
from appliance.service.health import Health
from appliance.service.led import StatusLed, VirtualLed, create_led
from appliance.service.loop import ServiceLoop
from appliance.service.notify import Notifier
from appliance.service.parts import LaterLed, sync_health
from appliance.service.ports import Services
from appliance.service.worker import Worker
from appliance.state.store import Store, StoreError

log = logging.getLogger(__name__)

BuildServices = Callable[[Any, Design, Path], Services]


def read_design_file(path: str | Path, settings: Any = None) -> Design:
    """A design from a DXF (imported with ``settings``) or a components.json; bad files raise
    BadInputError."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        from appliance.design.model import load_design

        return load_design(path)
    from appliance.design.importer import import_design

    return import_design(path, settings)


def store_path(configured: Path | None, base: Path) -> Path:
    """Where the store lives: configured, else systemd's StateDirectory, else ~/.local/state."""
    if configured is not None:
        return configured if configured.is_absolute() else base / configured
    state_dir = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    if state_dir:
        return Path(state_dir) / "framewright.db"
    return Path.home() / ".local" / "state" / "framewright" / "framewright.db"


def set_store_aside(path: Path) -> Path | None:
    """Rename a store (and its WAL files) so the next start begins empty; nothing is deleted."""
    if not path.exists():
        return None
    stamp = time.strftime("%Y%m%d-%H%M%S")
    kept = path.with_name(f"{path.name}.bak-{stamp}")
    for suffix in ("", "-wal", "-shm"):
        part = Path(str(path) + suffix)
        if part.exists():
            part.rename(Path(str(kept) + suffix))
    return kept


def open_led(settings: Any, health: Health | None = None) -> StatusLed:
    """The configured LED; a missing device is logged, shown on /health and opened again in
    the background (the patterns are kept in memory until then)."""
    try:
        return create_led(settings)
    except (FramewrightError, OSError, ImportError) as exc:
        log.error("status LED unavailable (%s); retrying in the background", exc)
        if health is not None:
            health.down("led", f"status LED unavailable: {exc}; retrying")
        if settings.type == "virtual":
            return VirtualLed()
        return LaterLed(lambda: create_led(settings), str(exc))  # type: ignore[return-value]


def open_store(path: Path, health: Health, mark_every_s: float = 0.0
               ) -> tuple[Store, str | None]:
    """The store; one that cannot be opened or fails its check is set aside (kept, never
    deleted) and a fresh one started. Returns the store and what happened, if anything."""
    try:
        store = Store(path, mark_every_s)
        store.check()
        return store, None
    except StoreError as exc:
        problem = str(exc)
    try:
        kept = set_store_aside(path)
        store = Store(path, mark_every_s)
    except (StoreError, OSError) as exc:  # not even a fresh one: run on, but in fault
        log.error("no store can be opened at %s: %s", path, exc)
        health.down("store", f"cannot open a store at {path}: {exc}")
        return Store(":memory:"), None
    where = f"kept as {kept.name}" if kept is not None else "nothing to keep"
    message = f"the store could not be opened ({problem}); {where}, a fresh one was started"
    health.raise_attention("store", message)
    return store, message


def watchdog_deadlines(config: Any, watchdog_s: float) -> None:
    """No VLM request may take more than a quarter of the watchdog interval."""
    limit = watchdog_s / 4
    for backend in config.agents.chain:
        if getattr(backend, "timeout_s", None) is not None and backend.timeout_s > limit:
            log.info("%s timeout %.1f s capped at %.1f s (watchdog %.0f s)", backend.type,
                     backend.timeout_s, limit, watchdog_s)
            backend.timeout_s = limit


def design_in_force(store: Store, config: Any) -> tuple[int, Design]:
    """The latest stored design version; the configured design only when the store has none."""
    found = store.design()
    if found is not None:
        version, data = found
        return version, parse_design(data, f"{store.path} (design version {version})")
    design = read_design_file(Path(config.design), config.design_import)
    version = store.add_design(design.model_dump(mode="json"), str(config.design))
    store.add_event("design", "info", f"design {design.frame_id} stored as version {version}",
                    {"version": version, "source": str(config.design)})
    return version, design


def make_authenticator(settings: Any, say: Callable[[str], None]) -> Authenticator:
    """Token and PIN from systemd credentials or root-only files; else a PIN for this run."""
    token = load_secret(settings.token_credential, settings.token_file, "site token")
    pin = load_secret(settings.pin_credential, settings.pin_file, "crew PIN")
    if not token and not pin:
        pin = f"{secrets.randbelow(10**6):06d}"
        say(f"no site token or crew PIN configured: crew PIN for this run is {pin}")
    return Authenticator(token, pin, settings.max_failures, settings.failure_window_s,
                         settings.lockout_s, global_failures=settings.global_failures,
                         max_lockout_s=settings.max_lockout_s)


@dataclass
class HttpServer:
    """uvicorn in a background thread, so the loop owns the main thread and the signals."""

    server: Any
    thread: threading.Thread
    scheme: str = "http"

    @property
    def url(self) -> str:
        """Where it listens."""
        sock = self.server.servers[0].sockets[0]
        host, port = sock.getsockname()[:2]
        return f"{self.scheme}://{host}:{port}/"

    def stop(self) -> None:
        """Ask uvicorn to exit and wait for it."""
        self.server.should_exit = True
        self.thread.join(timeout=10)


def start_http(app: Any, host: str, port: int, tls: Any = None) -> HttpServer:
    """Start uvicorn on host:port in a thread and wait until it accepts connections (HTTPS
    with `tls`, an appliance.service.tls.Tls)."""
    import uvicorn

    extra: dict[str, Any] = ({"ssl_certfile": str(tls.cert), "ssl_keyfile": str(tls.key)}
                             if tls else {})
    config = uvicorn.Config(app, host=host, port=port, log_level="warning", access_log=False,
                            timeout_graceful_shutdown=2, lifespan="off", **extra)
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="http", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise FramewrightError(f"the HTTP server could not listen on {host}:{port}")
        time.sleep(0.02)
    return HttpServer(server, thread, "https" if tls else "http")


class Progress:
    """Terminal progress: one line whenever the installed count, plan or health changes."""

    def __init__(self, loop: ServiceLoop, out: Any = None) -> None:
        self.loop, self.out = loop, out or sys.stdout
        self.last: tuple[Any, ...] = ()

    def __call__(self) -> None:
        loop = self.loop
        total = len(loop.services.design.ids())
        busy = ", ".join(f"{c}<-{r}" for c, r in sorted(loop.assignments().items())[:4])
        key = (len(loop.installed), busy, loop.health.overall(), loop.done)
        if key == self.last:
            return
        self.last = key
        bar = "#" * int(20 * len(loop.installed) / max(1, total))
        print(f"cycle {loop.cycle_no:5d} [{bar:<20}] {len(loop.installed):3d}/{total} installed"
              f"  {loop.health.overall():9s} {busy}", file=self.out, flush=True)


def bind_world(loop: ServiceLoop) -> None:
    """The simulated crew confirms through the same path as the HTTP interface."""
    world = loop.services.extra.get("world")
    if world is not None:
        world.confirm = loop.confirm


def reflect_parts(loop: ServiceLoop) -> None:
    """Parts still opening (camera, cobots, model) and LED trouble onto /health."""
    sync_health(loop.health, loop.services.extra.get("parts") or {})
    refresh = getattr(loop.led, "refresh", None)
    if refresh is not None:
        refresh()  # an LED that opened since shows the current pattern
    problem = getattr(loop.led, "problem", "")
    if problem:
        loop.health.degraded("led", problem)
    elif "led" in loop.health.parts and loop.health.parts["led"].status != "ok":
        loop.health.ok("led", "status LED open")


def loop_callbacks(loop: ServiceLoop, notifier: Notifier, worker: Worker, hooks: Any,
                   progress: Callable[[], None] | None = None
                   ) -> tuple[Callable[[], None], Callable[[], None]]:
    """The loop's after-cycle and between-cycles callbacks: liveness marks for the watchdog,
    parts onto /health, the update hooks, the stick read in the worker."""
    per_cycle = hooks.then(progress)
    retention = loop.settings.retention
    next_prune = [time.monotonic() + 60.0]  # not in the busy first minute

    def prune() -> None:
        deleted = loop.store.prune(time.time() - retention.keep_days * 86400)
        if any(deleted.values()):
            log.info("store pruned: %s", deleted)

    def after_cycle() -> None:
        notifier.idle()
        reflect_parts(loop)
        per_cycle()

    def between() -> None:
        notifier.busy()  # a loop stuck here is not pinged either
        worker.drain()
        if time.monotonic() >= next_prune[0]:
            next_prune[0] = time.monotonic() + retention.prune_every_s
            worker.submit("prune", prune)
        if hooks.poll is not None and hooks.safe_point is not None:
            worker.submit("usb", hooks.poll)  # reading and verifying a stick: in the worker
            hooks.safe_point()
        else:
            hooks.between()
        notifier.idle()

    return after_cycle, between


def run_service(config: Any, base: Path, build: BuildServices, *, max_cycles: int | None = None,
                until_done: bool = False, host: str | None = None, port: int | None = None,
                quiet: bool = False) -> int:
    """Run the appliance until SIGTERM/SIGINT, `max_cycles` or (with `until_done`) completion."""
    settings = config.service

    def say(text: str) -> None:
        print(text, flush=True)  # the address, a run's PIN and the summary even with --quiet

    notifier = Notifier()
    health = Health(settings.fault_after)
    led = open_led(settings.led, health)
    led.show("booting")
    watchdog_deadlines(config, notifier.watchdog_s or settings.watchdog_s)
    store, store_problem = open_store(store_path(settings.store, base), health,
                                      settings.retention.mark_every_s)
    try:
        version, design = design_in_force(store, config)
        services = build(config, design, base)
    except BadInputError as exc:
        led.show("fault")
        store.add_event("fault", "fault", f"cannot start: {exc.one_line()}")
        store.close()
        raise
    loop = ServiceLoop(settings, store, services, version, led, notifier, health=health)
    loop.settings_site = config.site_name
    if store_problem is not None:
        loop.event("store", "attention", store_problem)
    bind_world(loop)
    loop.resume()
    reflect_parts(loop)
    auth = make_authenticator(settings.auth, say)
    from appliance.service.sessions import SessionKeeper

    auth.keeper = SessionKeeper(store.path)  # a phone stays logged in across restarts
    from appliance.fleet.service import start_cell_link
    from appliance.service.tls import tls_for
    from appliance.updates.service import attach

    hooks = attach(config, base, build, loop, bind_world)
    loop.fleet = start_cell_link(config, base, loop, store.path, hooks.updates.receive)
    bind = host or settings.http.host
    tls = tls_for(settings.http, bind, store.path.parent)
    app = create_app(config, AppServices(loop, auth, updates=hooks.updates,
                                         tls_fingerprint=tls.fingerprint if tls else None,
                                         tls_cert=tls.cert if tls else None))
    http = start_http(app, bind, settings.http.port if port is None else port, tls)
    say(f"status page: {http.url}" + (f" (certificate SHA-256 {tls.fingerprint})" if tls else ""))
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    progress = Progress(loop) if not quiet else None
    worker = Worker()
    after_cycle, between = loop_callbacks(loop, notifier, worker, hooks, progress)
    notifier.start_liveness()
    try:
        loop.run(stop, max_cycles=max_cycles, until_done=until_done, after_cycle=after_cycle,
                 between=between)
    finally:
        notifier.stop_liveness()
        loop.stopping.set()
        http.stop()
        worker.join()
        try:
            store.mark_cycle(loop.cycle_no, force=True)  # the exact resume point
        except StoreError as exc:
            log.error("last cycle not stored: %s", exc)
        if loop.fleet is not None:
            loop.fleet.stop()
        loop.shutdown()
        hooks.updates.ledger.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
    say(f"stopped after cycle {loop.cycle_no}: {len(loop.installed)}/"
        f"{len(loop.services.design.ids())} installed; agents asked in "
        f"{loop.counters['agent_runs']} cycles, {loop.counters['replans']} replans")
    return 0
