"""Freed frame buffers go back to the system after a cycle."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# Run in a fresh process: the heap of a test process that ran other tests first has free
# chunks of its own, so the 1 MB blocks below would not necessarily stretch it.
_PROGRAM = """
import json
from pathlib import Path
import numpy as np
from appliance.service.memory import trim

def rss():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024

large = np.ones(16 << 20, np.uint8)
del large  # one large free: glibc raises its mmap threshold, later arrays come from the heap
base = rss()
big, pins = [], []
for _ in range(100):  # 100 x 1 MB on the heap, each pinned by a small block after it
    big.append(np.ones(1 << 20, np.uint8))
    pins.append(np.ones(8192, np.uint8))
before = rss()
big.clear()
kept = rss()
trimmed = trim()
print(json.dumps({"base": base, "before": before, "kept": kept, "after": rss(),
                  "trimmed": trimmed, "pins": len(pins)}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_trim_returns_freed_frame_buffers(repo_root) -> None:
    out = subprocess.run([sys.executable, "-c", _PROGRAM], cwd=repo_root, capture_output=True,
                         text=True, timeout=60, check=True).stdout
    m = json.loads(out)
    assert m["trimmed"] and m["pins"] == 100
    assert m["before"] - m["base"] > 90, m
    assert m["kept"] - m["after"] > 20 and m["after"] - m["base"] < 15, m
