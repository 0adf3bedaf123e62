"""Logging goes to journald (priority, identifier) when stderr is systemd's journal stream."""

from __future__ import annotations

import logging
import os

from appliance.service.logs import setup_logging


def test_journal_stream_gets_the_journal_handler_and_a_terminal_plain_text(tmp_path):
    root = logging.getLogger()
    before = (list(root.handlers), root.level)
    try:
        with (tmp_path / "stream").open("w") as stream:
            st = os.fstat(stream.fileno())
            env = {"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}
            assert setup_logging(stream=stream, environ=env) == "journal"
            handler = root.handlers[0]
            sent: list[dict] = []
            handler.send = lambda text, *_, **fields: sent.append({**fields, "MESSAGE": text})
            logging.getLogger("appliance.test").error("camera down: %s", "unplugged")
            assert sent[0]["MESSAGE"] == "camera down: unplugged"
            assert sent[0]["PRIORITY"] == "3" and sent[0]["SYSLOG_IDENTIFIER"] == "framewright"
            assert setup_logging(quiet=True, stream=stream, environ={}) == "text"
            assert setup_logging(stream=stream, environ={"JOURNAL_STREAM": "1:2"}) == "text"
    finally:
        root.handlers[:] = before[0]
        root.setLevel(before[1])
