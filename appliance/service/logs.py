"""Logging: to journald (priorities, SyslogIdentifier) under systemd, plain text on a terminal.

systemd sets $JOURNAL_STREAM to the device and inode of the stream it connected to stderr;
when stderr is that stream the journal handler of systemd-python is used (each record with
its priority, logger name and SYSLOG_IDENTIFIER), else a plain one-line text format.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import Any

IDENTIFIER = "framewright"
TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def under_journald(stream: Any = None, environ: dict[str, str] | None = None) -> bool:
    """Whether `stream` (stderr) is the journal stream systemd gave this process."""
    env = os.environ if environ is None else environ
    value = env.get("JOURNAL_STREAM", "")
    if ":" not in value:
        return False
    try:
        st = os.fstat((stream or sys.stderr).fileno())
    except (OSError, ValueError, AttributeError):
        return False
    return value == f"{st.st_dev}:{st.st_ino}"


def setup_logging(quiet: bool = False, stream: Any = None,
                  environ: dict[str, str] | None = None) -> str:
    """Configure the root logger; returns "journal" or "text"."""
    level = logging.WARNING if quiet else logging.INFO
    handler: logging.Handler
    kind = "text"
    if under_journald(stream, environ):
        try:
            from systemd.journal import JournalHandler

            handler = JournalHandler(SYSLOG_IDENTIFIER=IDENTIFIER)
            kind = "journal"
        except ImportError:
            handler = logging.StreamHandler(stream or sys.stderr)
            handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    else:
        handler = logging.StreamHandler(stream or sys.stderr)
        handler.setFormatter(logging.Formatter(TEXT_FORMAT))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level)
    return kind
