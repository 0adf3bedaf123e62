"""Store benchmark: flash writes per hour at the default cycle rate, and the database size
after a simulated 30-day run with the default retention.

1. A real service loop (real planner, executor and virtual cobots, the simulated crew, the
   truth camera of tests/service/stages.py) builds the reference frame from an empty table;
   the store counts its committed writes. The loop runs on a simulated clock at the default
   `loop_hz`, so the throttled cycle marker behaves as on the box.
2. 30 days are replayed into a fresh store: 8 frames a day (one per working hour) with the
   rows the loop wrote for one frame (their real JSON), hourly pruning with the default
   `keep_days`; the file size (database + WAL) is printed at the end.
The crew pace of the simulator (a member every few seconds) is faster than a real crew, so
writes while building are an upper bound.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


def _frame_run(tmp: Path) -> tuple[dict[str, list[tuple]], int, int, float]:
    """Build one frame; returns the rows written, writes while building, cycles, idle writes/h."""
    from appliance.config import AppConfig
    from appliance.service.led import VirtualLed
    from appliance.service.loop import ServiceLoop
    from appliance.state.store import Store
    from tests.fixtures.reference_frame import provisional_design
    from tests.service.stages import build_test_services

    config = AppConfig.model_validate({"service": {"usb": {"enabled": False}}})
    settings = config.service
    now = [0.0]
    store = Store(tmp / "run.db", settings.retention.mark_every_s, clock=lambda: now[0])
    design = provisional_design()
    version = store.add_design(design.model_dump(mode="json"), "bench")
    loop = ServiceLoop(settings, store, build_test_services(config, design), version, VirtualLed())
    start_writes, cycles = store.writes, 0
    while not loop.done and cycles < 5000:
        loop.cycle()
        now[0] += 1 / settings.loop_hz
        cycles += 1
    building = store.writes - start_writes
    idle_start, idle_cycles = store.writes, 2000
    for _ in range(idle_cycles):
        loop.cycle()
        now[0] += 1 / settings.loop_hz
    idle_per_hour = (store.writes - idle_start) / (idle_cycles / settings.loop_hz / 3600)
    rows = {
        "states": store._rows("SELECT cycle, design_version, installed, state_json FROM states"),
        "plans": store._rows("SELECT cycle, design_version, plan_json FROM plans"),
        "events": store._rows("SELECT kind, severity, message, data_json FROM events"),
    }
    loop.shutdown()
    return rows, building, cycles, idle_per_hour


def _thirty_days(tmp: Path, rows: dict[str, list[tuple]], keep_days: float) -> tuple[float, int]:
    """Replay 30 days of frames into a fresh store with hourly pruning; (MB, rows left)."""
    from appliance.state.store import Store

    store = Store(tmp / "30d.db")
    day0 = time.time() - 30 * 86400
    sql = {"states": "INSERT INTO states (created, cycle, design_version, installed, state_json)"
                     " VALUES (?, ?, ?, ?, ?)",
           "plans": "INSERT INTO plans (created, cycle, design_version, plan_json) VALUES (?, ?, ?, ?)",
           "events": "INSERT INTO events (created, kind, severity, message, data_json) "
                     "VALUES (?, ?, ?, ?, ?)"}
    for hour in range(30 * 24):
        t = day0 + hour * 3600
        if 7 <= hour % 24 < 15:  # a working day: one frame an hour
            with store._lock:
                store._db.execute("BEGIN")
                for table, table_rows in rows.items():
                    store._db.executemany(sql[table], [(t, *r) for r in table_rows])
                store._db.execute("COMMIT")
        store.prune(t - keep_days * 86400)
    store.close()
    size = sum(p.stat().st_size for p in tmp.glob("30d.db*"))
    left = Store(tmp / "30d.db")
    count = sum(left.count(t) for t in ("states", "plans", "events"))  # type: ignore[arg-type]
    left.close()
    return size / 1e6, count


def main() -> None:
    """Print the store's figures."""
    from appliance.service.settings import ServiceSettings

    settings = ServiceSettings()
    with tempfile.TemporaryDirectory() as tmp:
        rows, building, cycles, idle_per_hour = _frame_run(Path(tmp))
        frame_rows = sum(len(r) for r in rows.values())
        per_hour_building = idle_per_hour + building  # one frame an hour
        print(f"store writes per hour, idle table at {settings.loop_hz:g} Hz: {idle_per_hour:.0f} "
              f"(target <= 1000; was {settings.loop_hz * 3600:.0f} with a write every cycle)")
        print(f"store writes per hour while building (one frame an hour, {frame_rows} rows, "
              f"{building} writes in {cycles} cycles): {per_hour_building:.0f} (target <= 2000)")
        size_mb, left = _thirty_days(Path(tmp), rows, settings.retention.keep_days)
        print(f"store size after 30 simulated days (8 frames a day, keep "
              f"{settings.retention.keep_days:g} days): {size_mb:.1f} MB, {left} rows "
              "(target <= 200 MB)")


if __name__ == "__main__":
    main()
