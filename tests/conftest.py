"""Shared fixtures."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

# One-shot commands cache calibrations per camera; tests (and their subprocesses) keep theirs
# in a folder of their own, never in the user's ~/.cache.
os.environ.setdefault("FRAMEWRIGHT_CACHE_DIR", tempfile.mkdtemp(prefix="framewright-test-cache-"))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO
