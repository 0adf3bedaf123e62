"""The live RealSense driver, run for real on a librealsense software device.

The software device is bound to the same rs.pipeline / filters / align code a USB camera
uses; only the time base of the back-off is a test clock (so no test sleeps).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyrealsense2")

from appliance.camera.base import is_new_frame  # noqa: E402
from appliance.camera.errors import (  # noqa: E402
    CameraDisconnectedError,
    CameraTimeoutError,
    CameraUnavailableError,
)
from appliance.camera.settings import RealSenseCamera, RetrySettings  # noqa: E402
from drivers.realsense.live import Backoff, RealSenseLiveCamera  # noqa: E402
from drivers.realsense.software import SoftwareCamera, SoftwareDeviceProvider  # noqa: E402
from tests.camera.helpers import camera_info, frames  # noqa: E402

W, H = 320, 240


class TestClock:
    """A monotonic clock that sleep() advances; `on_sleep` runs after each wait."""

    __test__ = False

    def __init__(self) -> None:
        self.now = 100.0
        self.waits: list[float] = []
        self.on_sleep = lambda: None

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.waits.append(round(seconds, 6))
        self.now += seconds
        self.on_sleep()


def _camera(plugged: bool = True, filters: list[str] | None = None, attempts: int = 5):
    device = SoftwareCamera(camera_info(W, H), fps=30, serial="SW-TEST-1")
    provider = SoftwareDeviceProvider(device, plugged=plugged)
    clock = TestClock()
    settings = RealSenseCamera(
        serial="SW-TEST-1", width=W, height=H, fps=30, filters=filters or [],
        retry=RetrySettings(attempts=attempts, initial_delay_s=0.5, factor=2.0, max_delay_s=3.0),
    )
    cam = RealSenseLiveCamera(settings, provider=provider, sleep=clock.sleep, clock=clock)
    return cam, device, provider, clock


def test_backoff_grows_exponentially_up_to_the_cap() -> None:
    backoff = Backoff(RetrySettings(initial_delay_s=0.5, factor=2.0, max_delay_s=3.0))
    assert [backoff.next_delay() for _ in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    backoff.reset()
    assert backoff.next_delay() == 0.5


def test_open_retries_with_backoff_until_the_device_appears() -> None:
    cam, _device, provider, clock = _camera(plugged=False)
    clock.on_sleep = lambda: provider.plug() if len(clock.waits) == 3 else None
    cam.open()
    assert clock.waits == [0.5, 1.0, 2.0]
    assert len(cam.attempts) == 4 and cam.health().ok
    cam.close()


def test_no_device_is_unavailable_after_the_configured_attempts() -> None:
    cam, _device, _provider, clock = _camera(plugged=False, attempts=3)
    with pytest.raises(CameraUnavailableError, match="no RealSense device connected"):
        cam.open()
    assert len(cam.attempts) == 3 and clock.waits == [0.5, 1.0]
    assert cam.health().status == "down"


def test_wrong_serial_is_unavailable_and_names_what_was_found() -> None:
    cam, _device, _provider, _clock = _camera(attempts=1)
    cam.settings = cam.settings.model_copy(update={"serial": "OTHER"})
    with pytest.raises(CameraUnavailableError, match="OTHER not connected .found SW-TEST-1"):
        cam.open()


def test_live_frames_arrive_bit_exact_with_intrinsics_and_frame_numbers() -> None:
    cam, device, _provider, _clock = _camera()
    made = frames(3, W, H)
    with cam:
        got = []
        for k, frame in enumerate(made):
            device.push(frame, 40 + k, 5000.0 + 33.3 * k)
            got.append(cam.read(timeout_s=2.0))
    assert [f.index for f in got] == [40, 41, 42]
    for want, have in zip(made, got, strict=True):
        assert np.array_equal(have.color, want.color) and np.array_equal(have.depth, want.depth)
        assert have.camera.model_dump(exclude={"T_camera_design"}) == want.camera.model_dump(
            exclude={"T_camera_design"}
        )
    assert got[1].meta["device_timestamp_ms"] == pytest.approx(5033.3)


def test_frames_that_stop_are_a_timeout_while_the_device_is_present() -> None:
    cam, device, _provider, _clock = _camera()
    frame = frames(1, W, H)[0]
    with cam:
        device.push(frame, 1, 1000.0)
        first = cam.read(timeout_s=2.0)
        with pytest.raises(CameraTimeoutError):
            cam.read(timeout_s=0.1)  # the same frame is never handed out twice
        assert cam.health().status == "down"
        device.push(frame, 2, 1033.3)  # an unchanged scene: same pixels, new capture
        second = cam.read(timeout_s=2.0)
    assert cam.health().status != "ok" and second.index == 2
    assert np.array_equal(first.color, second.color) and is_new_frame(first, second)


def test_unplugged_mid_stream_is_a_disconnect_then_reconnects_with_backoff() -> None:
    cam, device, provider, clock = _camera()
    frame = frames(1, W, H)[0]
    cam.open()
    device.push(frame, 1, 1000.0)
    cam.read(timeout_s=2.0)
    provider.unplug()
    with pytest.raises(CameraDisconnectedError, match="disconnected while streaming"):
        cam.read(timeout_s=0.1)
    attempts_before = len(cam.attempts)
    with pytest.raises(CameraUnavailableError):
        cam.read(timeout_s=0.2)  # one attempt, then the 0.5 s back-off exceeds the budget
    assert len(cam.attempts) == attempts_before + 1
    with pytest.raises(CameraUnavailableError, match="next in"):
        cam.read(timeout_s=0.2)  # still inside the back-off window: no new attempt
    assert len(cam.attempts) == attempts_before + 1
    provider.plug()
    clock.now += 0.5
    with pytest.raises(CameraTimeoutError):
        cam.read(timeout_s=0.1)  # reconnected; the device has sent nothing yet
    device.push(frame, 7, 2000.0)
    assert cam.read(timeout_s=2.0).index == 7 and cam.health().ok
    cam.close()
    assert cam.health().status == "closed"


def test_post_processing_filters_run_and_keep_the_colour_resolution() -> None:
    cam, device, _provider, _clock = _camera(filters=["decimation", "spatial", "temporal", "hole_filling"])
    frame = frames(1, W, H)[0]
    depth = np.full((H, W), 7600, np.uint16)  # 3.8 m at 0.5 mm units
    depth[60:120, 80:200] = 7320  # a member 0.14 m above the table
    depth[::7, ::5] = 0  # scattered holes
    frame.depth = depth
    with cam:
        device.push(frame, 1, 1000.0)
        got = cam.read(timeout_s=2.0)
    assert got.depth.shape == (H, W) and got.color.shape == (H, W, 3)
    assert (got.depth == 0).mean() < (depth == 0).mean() / 4  # hole filling filled most holes
    assert abs(int(np.median(got.depth[70:110, 90:190])) - 7320) < 40
    assert abs(int(np.median(got.depth[150:230, 10:300])) - 7600) < 40
