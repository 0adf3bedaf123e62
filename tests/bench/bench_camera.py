"""Camera figures: playback rate of a recorded 1280x720 sequence, folder-camera read rate."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from appliance.camera.errors import EndOfStreamError
from appliance.camera.frame import CameraInfo, Frame, write_frame_dir
from appliance.camera.registry import open_camera
from appliance.camera.settings import FolderCamera, RecordingCamera

FRAMES = 60


def _frames(count: int) -> list[Frame]:
    """A table at 3.8 m with raised members and textured colour, slightly different per frame."""
    rng = np.random.default_rng(0)
    base = np.full((720, 1280), 3800, np.uint16)
    for x in range(200, 1100, 60):
        base[120:600, x : x + 7] = 3660
    yy, xx = np.mgrid[0:720, 0:1280]
    shade = (120 + 40 * np.sin(xx / 37.0) * np.cos(yy / 53.0)).astype(np.int32)
    grain = rng.integers(-6, 7, (720, 1280, 1))
    color = np.clip(shade[:, :, None] + grain + np.array([30, 10, -20]), 0, 255).astype(np.uint8)
    out = []
    for k in range(count):
        noise = rng.integers(-15, 16, base.shape).astype(np.int32)
        depth = np.clip(base.astype(np.int32) + noise, 0, 65535).astype(np.uint16)
        out.append(Frame(color=np.roll(color, k, axis=1), depth=depth, camera=CameraInfo(), index=k))
    return out


def _rate(cam: object) -> tuple[int, float]:
    n = 0
    start = time.perf_counter()
    with cam:  # type: ignore[attr-defined]
        while True:
            try:
                cam.read(timeout_s=5.0)  # type: ignore[attr-defined]
            except EndOfStreamError:
                break
            n += 1
    return n, time.perf_counter() - start


def main() -> None:
    """Print the figures."""
    from drivers.realsense.recorder import record_frames

    frames = _frames(FRAMES)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        start = time.perf_counter()
        record_frames(frames, root / "bench.db3")
        record_s = time.perf_counter() - start
        n, seconds = _rate(open_camera(RecordingCamera(path=root / "bench.db3")))
        assert n == FRAMES, f"playback returned {n} of {FRAMES} frames"
        print(f"camera_playback_fps_1280x720: {n / seconds:.1f} fps (target >= 30)")
        print(f"camera_record_fps_1280x720: {FRAMES / record_s:.1f} fps (target >= 10)")
        for k, frame in enumerate(frames[:20]):
            write_frame_dir(frame, root / "frames" / f"f{k:03d}")
        n, seconds = _rate(open_camera(FolderCamera(path=root / "frames")))
        print(f"camera_folder_fps_1280x720: {n / seconds:.1f} fps (target >= 5)")


if __name__ == "__main__":
    main()
