"""One CiA 402 twin in its own process on the cell's CAN bridge, taking faults on stdin.

`python -m tests.faultmatrix.twin_host --node-id 2 --port P --events F ...` (the arguments of
drivers.cobots.canopen.twin), then lines on stdin: `inject fault|protective_stop|
emergency_stop|lost`, `unplug` (its cable pulled: it neither hears nor answers the bus).
"""

from __future__ import annotations

import sys
import threading

from drivers.cobots.canopen.twin import ArmTwin, serve


def _commands(twin: ArmTwin) -> None:
    def read() -> None:
        for line in sys.stdin:
            words = line.split()
            if words[:1] == ["inject"]:
                twin.inject(words[1])
            elif words[:1] == ["unplug"]:
                twin.silent = True
                twin.node.network.disconnect()
            print("ok", flush=True)

    threading.Thread(target=read, daemon=True).start()


if __name__ == "__main__":
    raise SystemExit(serve(sys.argv[1:], ready=_commands))
