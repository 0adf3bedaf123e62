"""A live RealSense camera (pyrealsense2): colour + depth, filters, depth aligned to colour.

Devices are found through a DeviceProvider: `UsbDeviceProvider` asks librealsense's context
for USB cameras; `drivers.realsense.software.SoftwareDeviceProvider` offers a software device
(used to exercise this very code on machines without a camera). Connecting retries with
exponential back-off; a device that disappears mid-stream is CameraDisconnectedError, a
present device that sends nothing is CameraTimeoutError, and the next read() reconnects.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import pyrealsense2 as rs

from appliance.camera.base import Camera
from appliance.camera.errors import (
    CameraDisconnectedError,
    CameraTimeoutError,
    CameraUnavailableError,
)
from appliance.camera.frame import CameraInfo, Frame
from appliance.camera.recording import read_camera_pose
from appliance.camera.settings import RealSenseCamera, RetrySettings
from drivers.realsense.stream import FramesetReader


class DeviceProvider(Protocol):
    """Where devices come from: a context to stream in and the devices connected now."""

    def context(self) -> Any:
        """The rs.context pipelines are created in."""

    def devices(self) -> list[Any]:
        """The rs.device objects connected right now."""


class LazyContext:
    """The context() half of a DeviceProvider: one rs.context, created on first use."""

    def __init__(self) -> None:
        self._ctx: Any = None

    def context(self) -> Any:
        """The provider's rs.context (created on first use)."""
        if self._ctx is None:
            self._ctx = rs.context()
        return self._ctx


class UsbDeviceProvider(LazyContext):
    """Cameras on USB, as librealsense enumerates them."""

    def devices(self) -> list[Any]:
        """A fresh snapshot of connected devices."""
        return list(self.context().query_devices())


def serial_of(device: Any) -> str:
    """A device's serial number ('' when it has none)."""
    if device.supports(rs.camera_info.serial_number):
        return str(device.get_info(rs.camera_info.serial_number))
    return ""


class Backoff:
    """Exponential back-off delays: initial, initial*factor, ... capped at max_delay_s."""

    def __init__(self, retry: RetrySettings) -> None:
        self.retry = retry
        self.failures = 0

    def next_delay(self) -> float:
        """Delay before the next attempt after one more failure."""
        delay = self.retry.initial_delay_s * self.retry.factor**self.failures
        self.failures += 1
        return min(delay, self.retry.max_delay_s)

    def reset(self) -> None:
        """Forget failures after a success."""
        self.failures = 0


class RealSenseLiveCamera(Camera):
    """The overhead D435/D455 at width x height and fps, depth aligned to colour."""

    def __init__(
        self,
        settings: RealSenseCamera,
        *,
        provider: DeviceProvider | None = None,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__()
        self.settings = settings
        self.name = f"realsense {settings.serial}" if settings.serial else "realsense"
        self.provider: DeviceProvider = provider if provider is not None else UsbDeviceProvider()
        self.sleep, self.clock = sleep, clock
        self.backoff = Backoff(settings.retry)
        self.attempts: list[float] = []  # clock() of every connection attempt (for health/tests)
        self._pipeline: Any = None
        self._reader: FramesetReader | None = None
        self._serial: str | None = settings.serial
        self._pose: list[list[float]] | None = None
        self._next_attempt_at = 0.0

    # -- connecting ---------------------------------------------------------------------
    def _find(self) -> Any:
        devices = self.provider.devices()
        if not devices:
            raise CameraUnavailableError("no RealSense device connected", source=self.name)
        if self.settings.serial is None:
            return devices[0]
        for device in devices:
            if serial_of(device) == self.settings.serial:
                return device
        found = ", ".join(serial_of(d) for d in devices)
        raise CameraUnavailableError(
            f"device {self.settings.serial} not connected (found {found})", source=self.name
        )

    def _connect_once(self) -> None:
        self.attempts.append(self.clock())
        device = self._find()
        serial = serial_of(device)
        s = self.settings
        pipeline = rs.pipeline(self.provider.context())
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.depth, s.width, s.height, rs.format.z16, s.fps)
        config.enable_stream(rs.stream.color, s.width, s.height, rs.format.rgb8, s.fps)
        try:
            pipeline.set_device(device)
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise CameraUnavailableError(f"cannot start streaming: {exc}", source=self.name) from None
        self._serial = serial
        self._pipeline = pipeline
        self._reader = FramesetReader(
            pipeline, profile, T_camera_design=self._camera_pose(), align=s.align,
            filters=list(s.filters), source=self.name,
        )

    def _camera_pose(self) -> list[list[float]]:
        if self._pose is None:
            path = self.settings.camera_json
            self._pose = (
                read_camera_pose(path) if path else CameraInfo.model_validate({}).T_camera_design
            )
        return self._pose

    def _connect(self, budget_s: float, attempts: int) -> None:
        """Up to `attempts` tries within `budget_s`, waiting out the back-off before each.

        The back-off carries across calls, so a loop that keeps reading a lost camera does
        not hammer USB: each failure pushes the next allowed attempt further out.
        """
        deadline = self.clock() + budget_s
        last: CameraUnavailableError | None = None
        for _ in range(attempts):
            wait = self._next_attempt_at - self.clock()
            if wait > 0:
                if self.clock() + wait > deadline:
                    break
                self.sleep(wait)
            try:
                self._connect_once()
            except CameraUnavailableError as exc:
                last = exc
                self._next_attempt_at = self.clock() + self.backoff.next_delay()
            else:
                self.backoff.reset()
                self._next_attempt_at = 0.0
                return
        reason = last.reason if last is not None else "waiting to reconnect"
        retry_in = max(0.0, self._next_attempt_at - self.clock())
        raise CameraUnavailableError(
            f"{reason} ({len(self.attempts)} attempts, next in {retry_in:.1f} s)", source=self.name
        )

    def _open(self, timeout_s: float) -> None:
        self._connect(min(timeout_s, self.settings.open_timeout_s), self.settings.retry.attempts)

    # -- streaming ----------------------------------------------------------------------
    def _read(self, timeout_s: float) -> Frame:
        if self._reader is None:  # lost earlier: one reconnect round within this read's budget
            self._connect(timeout_s, self.settings.retry.attempts)
        assert self._reader is not None
        try:
            return self._reader.next_frame(timeout_s)
        except CameraTimeoutError:
            if not self._present():
                self._drop()
                raise CameraDisconnectedError(
                    f"device {self._serial or '(no serial)'} was disconnected while streaming",
                    source=self.name,
                ) from None
            raise
        except RuntimeError as exc:  # librealsense reports a lost device as a runtime error
            self._drop()
            raise CameraDisconnectedError(f"stream failed: {exc}", source=self.name) from None

    def _present(self) -> bool:
        devices = self.provider.devices()
        if not self._serial:
            return bool(devices)
        return self._serial in {serial_of(d) for d in devices}

    def _drop(self) -> None:
        pipeline, self._pipeline, self._reader = self._pipeline, None, None
        if pipeline is not None:
            try:
                pipeline.stop()
            except RuntimeError:
                pass  # already stopped by the device going away

    def _close(self) -> None:
        self._drop()
