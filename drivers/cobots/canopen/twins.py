"""Start the CAN bridge and one CiA 402 drive twin process per robot (`execution.canopen.twins: true`).

For running the whole appliance without hardware: the bridge (socketcand protocol on
127.0.0.1) is the bus, each robot's drive twin a separate process answering for all its axes. They outlive the
service on purpose (robots do not die with the box): a killed service leaves them running,
and they stop their motion when its heartbeat goes. Pid files under the runtime directory
keep a second start from doubling a node.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from appliance.execution.canopen_robots import ArmSettings, GantrySettings
from appliance.execution.settings import CanopenSettings

ROOT = Path(__file__).resolve().parents[3]


def runtime_dir(settings: CanopenSettings) -> Path:
    """Where the pid files and event logs of this bus's twins live."""
    base = Path(os.environ.get("RUNTIME_DIRECTORY") or tempfile.gettempdir())
    path = base / f"framewright-can-{settings.port}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


def _alive(pid_file: Path) -> bool:
    try:
        pid = int(pid_file.read_text())
        os.kill(pid, 0)
        return True
    except (OSError, ValueError):
        return False


def _spawn(args: list[str], pid_file: Path, log: Path) -> subprocess.Popen[bytes]:
    with log.open("ab") as out:
        proc = subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
    pid_file.write_text(str(proc.pid))
    return proc


def ensure_bridge(settings: CanopenSettings, timeout_s: float = 5.0) -> None:
    """Start the bridge on settings.host:port unless something already listens there."""
    if settings.interface != "socketcand" or _listening(settings.host, settings.port):
        return
    run = runtime_dir(settings)
    _spawn(["drivers.cobots.canopen.bridge", "--host", settings.host, "--port", str(settings.port)],
           run / "bridge.pid", run / "bridge.log")
    end = time.monotonic() + timeout_s
    while not _listening(settings.host, settings.port):
        if time.monotonic() > end:
            raise OSError(f"the CAN bridge did not come up on {settings.host}:{settings.port}")
        time.sleep(0.05)


def twin_nodes(robot: GantrySettings | ArmSettings, default_eds: str) -> str:
    """The drive twin's --nodes argument for a described robot: ID=EDS per axis."""
    axes = list(robot.axes.values()) if isinstance(robot, GantrySettings) else list(robot.joints)
    return ",".join(f"{a.node_id}={a.eds or default_eds}" for a in axes)


def ensure_drive_twin(settings: CanopenSettings, name: str, robot: GantrySettings | ArmSettings) -> Path:
    """Start the drive twin of one robot (all its axes, one process) unless it runs; returns its event log."""
    ensure_bridge(settings)
    run = runtime_dir(settings)
    events = run / f"{name}.events"
    pid_file = run / f"{name}.pid"
    if not _alive(pid_file):
        _spawn(["drivers.cobots.canopen.drive_twin", "--nodes", twin_nodes(robot, settings.eds),
                "--host", settings.host, "--port", str(settings.port), "--channel", settings.channel,
                "--box-node-id", str(settings.box_node_id), "--events", str(events), "--serve",
                "--enable-on-start"], pid_file,
               run / f"{name}.log")
    return events


def stop_twins(settings: CanopenSettings) -> None:
    """Terminate the twins and the bridge this bus started (tests, `make clean`)."""
    import signal

    for pid_file in runtime_dir(settings).glob("*.pid"):
        try:
            os.kill(int(pid_file.read_text()), signal.SIGTERM)
        except (OSError, ValueError):
            pass
        pid_file.unlink(missing_ok=True)
