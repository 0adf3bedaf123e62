"""Site token and crew PIN: where they come from and how failures are limited."""

from __future__ import annotations

import os

import pytest

from appliance.errors import BadInputError
from appliance.service.auth import Authenticator, load_secret


def test_world_readable_token_file_is_refused(tmp_path):
    f = tmp_path / "token"
    f.write_text("s3cret\n")
    os.chmod(f, 0o644)
    with pytest.raises(BadInputError, match="readable by group or others"):
        load_secret("framewright-token", f, "site token", environ={})


def test_private_token_file_is_read(tmp_path):
    f = tmp_path / "token"
    f.write_text("s3cret\n")
    os.chmod(f, 0o600)
    assert load_secret("framewright-token", f, "site token", environ={}) == "s3cret"


def test_systemd_credential_wins_over_the_file(tmp_path):
    (tmp_path / "framewright-token").write_text("from-systemd")
    assert load_secret("framewright-token", tmp_path / "nofile", "site token",
                       environ={"CREDENTIALS_DIRECTORY": str(tmp_path)}) == "from-systemd"


def test_token_pin_and_session_are_accepted_and_wrong_ones_are_not():
    auth = Authenticator("tok-abc", "471100")
    assert auth.check("a", token="tok-abc").ok
    assert auth.check("a", pin="471100").who == "pin"
    assert auth.check("a", session=auth.new_session()).ok
    assert not auth.check("a", token="tok-abd").ok
    assert not auth.check("a").ok


def test_repeated_failures_lock_the_client_out_even_with_the_right_pin():
    auth = Authenticator(None, "471100", max_failures=3, window_s=60, lockout_s=60)
    for _ in range(3):
        result = auth.check("10.0.0.9", pin="0000")
    assert result.retry_after_s > 0
    assert not auth.check("10.0.0.9", pin="471100").ok
    assert auth.check("10.0.0.10", pin="471100").ok  # another phone is not locked out
