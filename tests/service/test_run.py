"""`framewright run` as a real process: SIGKILL durability, resume, SIGTERM, systemd notify."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading

import httpx
import pytest

from tests.conftest import REPO

TOKEN = "run-test-token-abcdef012345"


def _config(tmp_path, loop_hz: float) -> str:
    cfg = tmp_path / "site.yaml"
    cfg.write_text(f"""
site_name: durability test
design: {REPO / 'configs/designs/reference-frame.dxf'}
camera: {{type: sim, setting: indoor, clutter: false, people: false, seed: 1}}
service:
  loop_hz: {loop_hz}
  store: {tmp_path / 'fw.db'}
  usb: {{enabled: false}}
  sim_crew: {{enabled: false}}
""")
    return str(cfg)


class Service:
    """One `framewright run` process and an HTTP client to it."""

    def __init__(self, tmp_path, loop_hz: float, env: dict[str, str] | None = None) -> None:
        creds = tmp_path / "creds"
        creds.mkdir(exist_ok=True)
        (creds / "framewright-token").write_text(TOKEN)
        full_env = {**os.environ, "CREDENTIALS_DIRECTORY": str(creds), **(env or {})}
        full_env.pop("NOTIFY_SOCKET", None) if not env or "NOTIFY_SOCKET" not in env else None
        self.log = tmp_path / f"service-{len(list(tmp_path.glob('service-*.log')))}.log"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "appliance.cli", "run", "--config", _config(tmp_path, loop_hz),
             "--port", "0", "--quiet"], cwd=REPO, env=full_env, stdout=subprocess.PIPE,
            stderr=self.log.open("w"), text=True)
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("status page: "):
                self.url = line.split(": ", 1)[1].strip()
                break
        else:
            raise AssertionError(f"service did not start: {self.log.read_text()[-2000:]}")
        self.client = httpx.Client(base_url=self.url, timeout=60, trust_env=False)

    def wait_cycle(self, after: int = 0) -> int:
        """Block on the event stream until a cycle numbered > `after` has finished."""
        with self.client.stream("GET", "/events") as stream:
            for line in stream.iter_lines():
                if line.startswith("data: "):
                    event = json.loads(line[6:])
                    if event["kind"] == "cycle" and event["data"]["cycle"] > after:
                        return int(event["data"]["cycle"])
        raise AssertionError("event stream ended")

    def close(self) -> None:
        self.client.close()
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)


@pytest.mark.slow
def test_sigkill_between_confirmation_and_next_cycle_loses_nothing_and_resumes(tmp_path):
    first = Service(tmp_path, loop_hz=0.05)  # 20 s between cycles: the kill lands in between
    try:
        cycle = first.wait_cycle()
        r = first.client.post("/confirm", headers={"Authorization": f"Bearer {TOKEN}"},
                              json={"component_id": "stud_5", "action": "installed",
                                    "request_id": "tap-kill-0001"})
        assert r.status_code == 200 and r.json()["stored"]
        os.kill(first.proc.pid, signal.SIGKILL)
        first.proc.wait(timeout=30)
        assert first.proc.returncode == -signal.SIGKILL
    finally:
        first.close()

    second = Service(tmp_path, loop_hz=0.05)
    try:
        resumed = second.wait_cycle()
        assert resumed > cycle  # the cycle count carries on from the store
        state = second.client.get("/state").json()
        assert "stud_5" in state["installed"]
        assert [c["request_id"] for c in second.client.get("/confirmations").json()] == [
            "tap-kill-0001"]
        replay = second.client.post("/confirm", headers={"Authorization": f"Bearer {TOKEN}"},
                                    json={"component_id": "stud_5", "action": "removed",
                                          "request_id": "tap-kill-0001"})
        assert replay.status_code == 409
        kinds = [e["data"].get("kind") for e in _backlog(second)]
        assert "resumed" in kinds
    finally:
        second.close()


def _backlog(service: Service) -> list[dict]:
    text = service.client.get("/events", params={"once": True}).text
    return [json.loads(line[6:]) for line in text.splitlines() if line.startswith("data: ")]


@pytest.mark.slow
def test_sigterm_stops_cleanly_after_a_calibration_and_systemd_hears_every_notice(tmp_path):
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    messages: list[str] = []

    def drain() -> None:  # like systemd, read the notify socket all the time
        while True:
            data = sock.recv(4096)
            if data == b"END":
                return
            messages.append(data.decode())

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    service = Service(tmp_path, loop_hz=5, env={"NOTIFY_SOCKET": path,
                                                "WATCHDOG_USEC": "200000"})
    try:
        cycle = service.wait_cycle(after=1)
        queued = service.client.post("/calibrate", headers={"Authorization": f"Bearer {TOKEN}"})
        assert queued.status_code == 202
        service.wait_cycle(after=cycle + 1)  # the next frame calibrates from the markers
        service.proc.send_signal(signal.SIGTERM)
        assert service.proc.wait(timeout=60) == 0
    finally:
        service.close()
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as end:
            end.sendto(b"END", path)
        reader.join(timeout=10)
        sock.close()
    assert messages[0].startswith("READY=1")
    assert "WATCHDOG=1" in messages
    assert any(m.startswith("STATUS=cycle") for m in messages)
    assert messages[-1].startswith("STOPPING=1")
    from appliance.state.store import Store

    store = Store(tmp_path / "fw.db")
    assert store.events()[-1]["kind"] == "stopped"
    calibration = store.calibration()
    assert calibration is not None and calibration["error_in"] < 1.0
