"""One UR emulator process for every UR test module (its state is reset between tests)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.drivers.ur.rig import NEAR_TARGET_Q, EmulatorProcess, spawn_emulator


@pytest.fixture(scope="session")
def emulator() -> Iterator[EmulatorProcess]:
    emu = spawn_emulator("--powered", "--unlock-delay", "1.0", "--reach-any", "--home-q", *map(str, NEAR_TARGET_Q))
    yield emu
    emu.close()
