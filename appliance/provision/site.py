"""Provision step: /etc/framewright/site.yaml and workcell.yaml from flags or answers.

An existing site file is the starting point: only the answers given change it, so running
the step again with the same flags changes nothing, and a box can be re-provisioned key by key.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from appliance.errors import BadInputError
from appliance.provision.core import Provision

HEADER = "# Framewright site configuration, written by `framewright provision` (keys: README).\n"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The site questions as flags (unset flags are asked on a terminal, else defaulted)."""
    g = p.add_argument_group("site")
    g.add_argument("--site-name", help="name shown on the status page")
    g.add_argument("--design", type=Path, help="design in force at first start (DXF/JSON)")
    g.add_argument("--workcell", type=Path, help="workcell.yaml to install (default: packaged)")
    g.add_argument("--camera", choices=("realsense", "sim"), help="camera type (box: realsense)")
    g.add_argument("--http-host", help="bind address (0.0.0.0 serves the LAN)")
    g.add_argument("--http-port", type=int, help="TCP port of the status page")
    g.add_argument("--lan-read-only", choices=("yes", "no"),
                   help="read-only pages without the PIN on the LAN")
    g.add_argument("--led", help="LED class device name in /sys/class/leds ('none': virtual)")
    g.add_argument("--cobot-driver", choices=("virtual", "canopen", "ur"),
                   help="how cobots are reached")
    g.add_argument("--can-channel", help="CAN interface of the cobots (e.g. can0)")
    g.add_argument("--can-bitrate", type=int, help="CAN bitrate, bit/s")


def _defaults() -> dict[str, Any]:
    from appliance.config import CONFIGS_DIR

    return {"site_name": "Framewright", "design": str(CONFIGS_DIR / "designs/reference-frame.dxf"),
            "camera": "realsense", "http_host": "0.0.0.0", "http_port": 8080,
            "lan_read_only": "yes", "led": "none", "cobot_driver": "virtual",
            "can_channel": "can0", "can_bitrate": 500000}


def _current(site: dict[str, Any]) -> dict[str, Any]:
    """The answers an existing site file already gives."""
    svc, ex = site.get("service", {}), site.get("execution", {})
    http, led, can = svc.get("http", {}), svc.get("led", {}), ex.get("canopen", {})
    found = {"site_name": site.get("site_name"), "design": site.get("design"),
             "camera": site.get("camera", {}).get("type"), "http_host": http.get("host"),
             "http_port": http.get("port"), "led": led.get("name"),
             "lan_read_only": {True: "yes", False: "no"}.get(http.get("lan_read_only")),
             "cobot_driver": ex.get("driver"), "can_channel": can.get("channel"),
             "can_bitrate": can.get("bitrate")}
    return {k: v for k, v in found.items() if v is not None}


def _answers(ctx: Provision, existing: dict[str, Any]) -> dict[str, Any]:
    """Flags win, then what the site file says, then a question on a terminal, then defaults."""
    out: dict[str, Any] = {}
    current = _current(existing)
    ask = ctx.args.interactive and sys.stdin.isatty()
    for key, default in _defaults().items():
        value = getattr(ctx.args, key, None)
        if value is None:
            value = current.get(key, default)
            if ask and key not in current:
                reply = input(f"{key.replace('_', ' ')} [{value}]: ").strip()
                value = type(default)(reply) if reply else value
        out[key] = str(value) if isinstance(value, Path) else value
    return out


def compose(existing: dict[str, Any], a: dict[str, Any]) -> dict[str, Any]:
    """The site file: the existing data with the answers applied."""
    site = dict(existing)
    site["site_name"] = a["site_name"]
    site["design"] = a["design"]
    site["workcell"] = "workcell.yaml"
    camera = dict(site.get("camera") or {})
    if camera.get("type") != a["camera"]:
        camera = {"type": a["camera"]}
    site["camera"] = camera
    svc = dict(site.get("service") or {})
    svc["http"] = {**(svc.get("http") or {}), "host": a["http_host"], "port": int(a["http_port"]),
                   "lan_read_only": a["lan_read_only"] == "yes"}
    svc["led"] = ({"type": "virtual"} if a["led"] in ("none", "", None)
                  else {"type": "sysfs", "name": a["led"]})
    site["service"] = svc
    ex = dict(site.get("execution") or {})
    ex["driver"] = a["cobot_driver"]
    if a["cobot_driver"] == "canopen":
        ex["canopen"] = {**(ex.get("canopen") or {}), "interface": "socketcan",
                     "channel": a["can_channel"], "bitrate": int(a["can_bitrate"])}
    site["execution"] = ex
    return site


def _validate(site: dict[str, Any], where: Path) -> None:
    from pydantic import ValidationError

    from appliance.config import AppConfig

    try:
        AppConfig.model_validate(site)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"])
        raise BadInputError(where, f"{key}: {err['msg']}") from None


def run(ctx: Provision) -> list[str]:
    """Write site.yaml (merged with what is there) and install workcell.yaml once."""
    from appliance.config import CONFIGS_DIR, read_yaml

    path = ctx.etc / "site.yaml"
    existing: dict[str, Any] = {}
    if path.exists():
        data, _ = read_yaml(path)
        existing = data if isinstance(data, dict) else {}
    answers = _answers(ctx, existing)
    site = compose(existing, answers)
    _validate(site, path)
    ctx.data["site"], ctx.data["answers"] = site, answers
    text = HEADER + yaml.safe_dump(site, sort_keys=False, default_flow_style=False)
    wrote = ctx.write(path, text, 0o644, replace=True)
    source = ctx.args.workcell or CONFIGS_DIR / "workcell.yaml"
    try:
        workcell_text = Path(source).read_text(encoding="utf-8")
    except OSError as exc:
        raise BadInputError(source, f"cannot read: {exc.strerror or exc}") from None
    if ctx.args.workcell is not None:
        from appliance.workcell import load_workcell

        load_workcell(source)  # refuse a bad workcell before it replaces a good one
    ctx.write(ctx.etc / "workcell.yaml", workcell_text, 0o644, replace=ctx.args.workcell is not None)
    host = answers["http_host"]
    shown = ctx.args.hostname if host in ("0.0.0.0", "::") else host
    from appliance.service.tls import is_loopback

    scheme = "http" if is_loopback(host) else "https"  # the LAN is served over HTTPS only
    return [f"site file: {ctx.on_box(path)} ({'written' if wrote else 'unchanged'})",
            f"status page: {scheme}://{shown}:{answers['http_port']}/"]
