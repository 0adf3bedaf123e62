"""A running service for HTTP tests: real loop, real store, real uvicorn on a loopback port.

Cycles are driven by the test (`svc.cycle()`), so every assertion sees a known state."""

from __future__ import annotations

import os
from dataclasses import dataclass

import httpx
import pytest

from appliance.config import AppConfig
from appliance.service.app import AppServices, create_app
from appliance.service.auth import Authenticator
from appliance.service.led import VirtualLed
from appliance.service.loop import ServiceLoop
from appliance.service.runner import HttpServer, start_http
from appliance.state.store import Store
from tests.fixtures.reference_frame import provisional_design
from tests.service.stages import build_test_services

TOKEN = "test-site-token-0123456789"
PIN = "471100"


@dataclass
class RunningService:
    loop: ServiceLoop
    http: HttpServer
    client: httpx.Client
    store: Store

    def cycle(self, n: int = 1) -> None:
        for _ in range(n):
            self.loop.cycle()

    @property
    def world(self):
        return self.loop.services.extra["world"]


def make_config(tmp_path, **service) -> AppConfig:
    data = {"service": {"store": str(tmp_path / "fw.db"), "usb": {"enabled": False},
                        "sim_crew": {"enabled": False}, **service}}
    return AppConfig.model_validate(data)


@pytest.fixture
def svc(tmp_path):
    config = make_config(tmp_path, contradict_cycles=3)
    design = provisional_design()
    store = Store(config.service.store)
    version = store.add_design(design.model_dump(mode="json"), "test")
    loop = ServiceLoop(config.service, store, build_test_services(config, design), version,
                       VirtualLed())
    loop.settings_site = "test cell"
    auth = Authenticator(TOKEN, PIN, max_failures=3, window_s=60, lockout_s=60)
    http = start_http(create_app(config, AppServices(loop, auth)), "127.0.0.1", 0)
    # as the box's own page sends it: writes carry the page's Origin (auth.OriginCheck)
    client = httpx.Client(base_url=http.url, timeout=10, trust_env=False,
                          headers={"Origin": http.url.rstrip("/")})
    os.environ.pop("NOTIFY_SOCKET", None)
    yield RunningService(loop, http, client, store)
    client.close()
    loop.stopping.set()
    http.stop()
    loop.shutdown()


def bearer() -> dict[str, str]:
    return {"Authorization": f"Bearer {TOKEN}"}
