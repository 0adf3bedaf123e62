"""The service as a real process with a part missing at boot: no camera, no CAN bus, a
damaged store, a root-owned LED delay_on. Each time HTTP answers within 10 s, /health
names the part, and the process keeps cycling (no exit, so no restart loop)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import REPO

# four service processes take 20-40 s: their own target (make test-box, run by .ci/run)
pytestmark = pytest.mark.skipif(not os.environ.get("FRAMEWRIGHT_BOX_TESTS"),
                                reason="real-process boot tests run in make test-box")

HTTP_WITHIN_S = 10.0  # on an otherwise idle machine of the box's size (2 cores)


def http_budget_s() -> float:
    """10 s, stretched by how far other work oversubscribes this machine's cores now (a
    shared CI or developer machine); the measured time is printed either way."""
    load = os.getloadavg()[0] / (os.cpu_count() or 1)
    return HTTP_WITHIN_S * min(4.0, max(1.0, load))

BASE = """
site_name: boot test
design: {design}
workcell: {workcell}
camera: {camera}
service:
  loop_hz: 4
  store: {store}
  usb: {{enabled: false}}
  sim_crew: {{enabled: false}}
{extra}
"""
SIM = "{type: sim, setting: indoor, clutter: false, people: false, seed: 1}"


def _led_dir(root: Path) -> str:
    led = root / "leds" / "framewright:status"
    led.mkdir(parents=True)
    for name, value in (("brightness", "0"), ("max_brightness", "1"), ("trigger", "none"),
                        ("delay_on", "500"), ("delay_off", "500")):
        (led / name).write_text(value)
    for name in ("delay_on", "delay_off"):  # as the kernel creates them: root's, 0644
        (led / name).chmod(0o444)
    return f"  led: {{type: sysfs, name: 'framewright:status', root: {root / 'leds'}}}"


CASES = {
    "no camera": dict(camera="{type: realsense, retry: {attempts: 1}}", part="camera"),
    "no CAN bus": dict(extra="execution: {driver: canopen, canopen: {interface: socketcan, "
                             "channel: fwnone0}}\nteam: {robots: [{name: cobot_1, payload_kg: 11, can_node_id: 1},"
                             " {name: cobot_2, payload_kg: 11, can_node_id: 2}]}", part="cobot_1", top=True),
    "damaged store": dict(part="store", damage=True),
    "root-owned LED delay_on": dict(led=True, part="led", drop_dac=True),
}


class Boot:
    """One `framewright run` process started for one case."""

    def __init__(self, tmp: Path, case: dict) -> None:
        store = tmp / "fw.db"
        if case.get("damage"):
            store.write_bytes(b"this is not an SQLite database" * 100)
        extra = case.get("extra", "") if case.get("top") else ""
        service_extra = _led_dir(tmp) if case.get("led") else ""
        text = BASE.format(design=REPO / "configs/designs/reference-frame.dxf", workcell="workcell.yaml",
                           camera=case.get("camera", SIM), store=store, extra=extra)
        if service_extra:
            text = text.replace("  sim_crew: {enabled: false}\n",
                                f"  sim_crew: {{enabled: false}}\n{service_extra}\n")
        config = tmp / "site.yaml"
        config.write_text(text)
        # a half-size camera (640 x 360, a D435 depth mode): cheap. Not a quarter: at 320 x 180
        # perception finds three small blobs above the empty table in every frame (and members
        # 1.1 in high); taken for people, they make the separation guard stop the robots
        small = (REPO / "configs/workcell.yaml").read_text()
        for key, full, half in (("width", 1280, 640), ("height", 720, 360), ("fx", 640.0, 320.0),
                                ("fy", 640.0, 320.0), ("cx", 640.0, 320.0), ("cy", 360.0, 180.0)):
            small = small.replace(f"  {key}: {full}\n", f"  {key}: {half}\n")
        (tmp / "workcell.yaml").write_text(small)
        cmd = [sys.executable, "-m", "appliance.cli", "run", "--config", str(config),
               "--port", "0", "--quiet"]
        if case.get("drop_dac"):  # root without DAC override: a 0444 file is read-only
            cmd = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search", "--", *cmd]
        env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
        if case.get("pin"):  # the crew PIN as systemd hands it over (LoadCredential=)
            credentials = tmp / "credentials"
            credentials.mkdir(mode=0o700, exist_ok=True)
            (credentials / "framewright-pin").write_text(case["pin"])
            env["CREDENTIALS_DIRECTORY"] = str(credentials)
        self.tmp, self.part = tmp, case["part"]
        self.log = tmp / "service.log"
        self.started = time.monotonic()
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                                     stderr=self.log.open("w"), text=True)

    def url(self) -> str:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("status page: "):
                return line.split(": ", 1)[1].strip()
        raise AssertionError(f"service exited: {self.log.read_text()[-3000:]}")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=30)


@pytest.fixture(params=list(CASES))
def boot(request, tmp_path):
    started = Boot(tmp_path, CASES[request.param])
    started.name = request.param
    yield started
    if started.proc.poll() is None:
        started.proc.kill()
    started.proc.wait(timeout=30)


def _health_until(client: httpx.Client, ok, deadline: float) -> dict:
    body: dict = {}
    first = True
    while first or time.monotonic() < deadline:
        first = False
        try:
            body = client.get("/health").json()
        except httpx.TransportError:
            body = {}
        if body and ok(body):
            return body
        time.sleep(0.1)
    raise AssertionError(f"/health never showed it: {body}")


def test_service_boots_without_the_part_and_names_it(boot):
    name, url = boot.name, boot.url()
    with httpx.Client(base_url=url, timeout=5, trust_env=False) as client:
        budget = http_budget_s()
        body = _health_until(client, lambda b: True, boot.started + budget)
        took = time.monotonic() - boot.started
        print(f"{name}: /health answered {took:.1f} s after the process started")
        assert took < budget
        named = _health_until(
            client, lambda b: b["parts"].get(boot.part, {}).get("status") in ("down", "degraded")
            or boot.part in b.get("attention", {}), time.monotonic() + 10)
        detail = named["parts"].get(boot.part, {}).get("detail") or named["attention"][boot.part]
        assert detail, named
        cycle = named["cycle"]
        later = _health_until(client, lambda b: b["cycle"] > cycle, time.monotonic() + 40)
        assert boot.proc.poll() is None  # still the same process: it never exited
        assert later["led"] in ("degraded", "attention", "fault") and body["version"]
        if name == "damaged store":
            kept = list(boot.tmp.glob("fw.db.bak-*"))
            assert kept and kept[0].read_bytes().startswith(b"this is not an SQLite")
            text = client.get("/events", params={"once": True}).text
            assert '"kind": "store"' in text and '"severity": "attention"' in text
