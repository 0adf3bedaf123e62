"""Provision step: systemd-networkd brings the cobots' CAN interface up at the site's bitrate."""

from __future__ import annotations

import argparse
from typing import Any

from appliance.provision.core import Provision

NETWORK = """# Written by `framewright provision` from /etc/framewright/site.yaml (execution.canopen).
[Match]
Name={channel}

[CAN]
BitRate={bitrate}
RestartSec=100ms
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """No flags of its own: the CAN settings are site answers."""


def network_file(can: dict[str, Any]) -> str:
    """The .network file for one CAN interface."""
    return NETWORK.format(channel=can.get("channel", "can0"), bitrate=int(can.get("bitrate",
                                                                                  500000)))


def run(ctx: Provision) -> list[str]:
    """Write /etc/systemd/network/80-framewright-<channel>.network when cobots are on CAN."""
    execution = ctx.data.get("site", {}).get("execution", {})
    can = execution.get("canopen", {})
    if execution.get("driver") != "canopen" or can.get("interface") != "socketcan":
        return []
    path = ctx.under(f"/etc/systemd/network/80-framewright-{can['channel']}.network")
    wrote = ctx.write(path, network_file(can), 0o644, replace=True)
    state = "written; systemctl restart systemd-networkd" if wrote else "unchanged"
    return [f"CAN: {can['channel']} at {can['bitrate']} bit/s ({ctx.on_box(path)}: {state})"]
