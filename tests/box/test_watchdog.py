"""The watchdog over a real notify socket: pinged while a VLM server hangs (a real OpenAI
back-end against a loopback server that never answers) and while the stick is read slowly
(the worker); not pinged once the loop thread is stuck in a stage."""

from __future__ import annotations

import socket
import threading
import time
from types import SimpleNamespace

from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.service.notify import Notifier
from appliance.service.runner import loop_callbacks
from appliance.service.worker import Worker
from appliance.state.store import Store
from tests.fixtures.reference_frame import provisional_design
from tests.service.conftest import make_config
from tests.service.stages import build_test_services


class NotifySocket:
    """A datagram socket read all the time, like systemd's; remembers when each ping came."""

    def __init__(self, path) -> None:
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.2)
        self.pings: list[float] = []
        self.messages: list[str] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096).decode()
            except TimeoutError:
                continue
            self.messages.append(data)
            if "WATCHDOG=1" in data:
                self.pings.append(time.monotonic())

    def pings_between(self, start: float, end: float) -> list[float]:
        return [t for t in self.pings if start <= t <= end]

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5)
        self.sock.close()


def _wait(condition, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def _max_gap(times: list[float], start: float, end: float) -> float:
    edges = [start, *times, end]
    return max(b - a for a, b in zip(edges, edges[1:], strict=False))


class HungServer:
    """Accepts connections on loopback and never answers."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.accepted: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.accepted.append(conn)

    def close(self) -> None:
        self.sock.close()
        for conn in self.accepted:
            conn.close()


def test_a_hung_vlm_server_leaves_the_watchdog_pinged(tmp_path):
    from appliance.agents.base import BackendUnavailableError, create_backend
    from appliance.config import AppConfig
    from appliance.service.runner import watchdog_deadlines

    watchdog_s = 2.0
    server, notify = HungServer(), NotifySocket(tmp_path / "notify.sock")
    notifier = Notifier({"NOTIFY_SOCKET": notify.path, "WATCHDOG_USEC": str(int(watchdog_s * 1e6))})
    config = AppConfig.model_validate({"agents": {"chain": [
        {"type": "openai", "base_url": f"http://127.0.0.1:{server.port}/v1", "model": "hung",
         "timeout_s": 30, "breaker_failures": 100}, {"type": "geometric"}]}})
    watchdog_deadlines(config, watchdog_s)  # as the runner does before building the chain
    assert config.agents.chain[0].timeout_s <= watchdog_s / 4
    vlm = create_backend(config.agents.chain[0])
    loop = _loop(tmp_path, notifier)
    estimate, failures = loop.services.estimator.estimate, []

    def estimator(frame):  # the VLM asked every cycle, as after each change on the table
        try:
            vlm.complete([{"role": "user", "content": "which members are installed?"}],
                         {"type": "object"}, "state")
        except BackendUnavailableError as exc:
            failures.append(str(exc))
        return estimate(frame)

    loop.services.estimator.estimate = estimator
    stop, thread, _ = _run(loop, notify.path, watchdog_s, None)
    try:
        _wait(lambda: loop.cycle_no >= 2)
        start = time.monotonic()
        time.sleep(2 * watchdog_s)
        end = time.monotonic()
        assert len(server.accepted) >= 3 and len(failures) >= 3  # hung, timed out, asked again
        assert _max_gap(notify.pings_between(start, end), start, end) < watchdog_s  # silent W: killed
    finally:
        stop.set()
        thread.join(timeout=10)
        notifier.stop_liveness()
        notify.close()
        server.close()
        vlm.close()
        loop.shutdown()


def _loop(tmp_path, notifier):
    config = make_config(tmp_path, loop_hz=20)
    design = provisional_design()
    store = Store(config.service.store)
    version = store.add_design(design.model_dump(mode="json"), "test")
    services = build_test_services(config, design)
    return ServiceLoop(config.service, store, services, version, VirtualLed(), notifier)


class Gate:
    """A stage that blocks while the gate is shut (a deadlock or a slow stick)."""

    def __init__(self) -> None:
        self.open = threading.Event()
        self.open.set()
        self.entered = threading.Event()

    def pass_through(self, *_args) -> None:
        if not self.open.is_set():
            self.entered.set()
            self.open.wait(30)


def _run(loop, notify_path, watchdog_s, between_hook):
    notifier = loop.notifier
    stop = threading.Event()
    worker = Worker()
    hooks = SimpleNamespace(poll=between_hook or (lambda: None), safe_point=lambda: None,
                            between=None, then=lambda other: (lambda: None))
    after, between = loop_callbacks(loop, notifier, worker, hooks)
    assert notifier.start_liveness()
    thread = threading.Thread(target=loop.run, args=(stop,),
                              kwargs={"after_cycle": after, "between": between}, daemon=True)
    thread.start()
    return stop, thread, worker


def test_a_slow_stick_is_read_in_the_worker_and_a_stuck_loop_is_not_pinged(tmp_path):
    watchdog_s = 2.0
    notify = NotifySocket(tmp_path / "notify.sock")
    notifier = Notifier({"NOTIFY_SOCKET": notify.path, "WATCHDOG_USEC": str(int(watchdog_s * 1e6))})
    loop = _loop(tmp_path, notifier)
    stick, stuck = Gate(), Gate()
    stick.open.clear()  # the stick read hangs from the start
    estimate = loop.services.estimator.estimate

    def estimator(frame):
        stuck.pass_through()
        return estimate(frame)

    loop.services.estimator.estimate = estimator
    stop, thread, worker = _run(loop, notify.path, watchdog_s, stick.pass_through)
    try:
        assert stick.entered.wait(10)
        _wait(lambda: loop.cycle_no >= 2)
        start = time.monotonic()
        time.sleep(2 * watchdog_s)
        end = time.monotonic()
        assert worker.busy("usb")  # still reading the stick
        cycles = loop.cycle_no
        assert _max_gap(notify.pings_between(start, end), start, end) < watchdog_s  # silent W: killed
        stuck.open.clear()  # now the loop thread itself gets stuck in a stage
        assert stuck.entered.wait(5)
        stuck_at = time.monotonic()
        time.sleep(1.5 * watchdog_s)
        late = notify.pings_between(stuck_at + watchdog_s, time.monotonic())
        assert late == []  # systemd would kill it now
        assert loop.cycle_no >= cycles
    finally:
        stuck.open.set()
        stick.open.set()
        stop.set()
        thread.join(timeout=10)
        notifier.stop_liveness()
        notify.close()
        loop.shutdown()
