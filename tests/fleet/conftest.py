"""A real Mosquitto for the fleet tests (Debian's package, installed by `make test`)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.fleet.broker import MOSQUITTO, Broker

CELLS = [("siteA", "cell1"), ("siteA", "cell2"), ("siteB", "cell1")]


@pytest.fixture(scope="module")
def broker(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Broker]:
    if not Path(MOSQUITTO).exists():
        pytest.fail("mosquitto is not installed (make test installs Debian's mosquitto)")
    b = Broker(tmp_path_factory.mktemp("broker"), CELLS)
    b.start()
    yield b
    b.stop()
