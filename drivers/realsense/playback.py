"""Play a RealSense recording (.db3 / .bag) through the live camera's pipeline path.

`config.enable_device_from_file` with real-time off, then the shared FramesetReader (the
filters / align / CameraInfo code the USB camera uses). T_camera_design comes from the
`FILE.db3.json` sidecar, else from `camera_json`, else the contract's default mounting.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import pyrealsense2 as rs

from appliance.camera.base import Camera
from appliance.camera.errors import CameraUnavailableError, CorruptRecordingError, EndOfStreamError
from appliance.camera.frame import CameraInfo, Frame
from appliance.camera.recording import Sidecar, read_camera_pose, read_sidecar
from appliance.camera.settings import RecordingCamera
from drivers.realsense.stream import FramesetReader


class RealSensePlaybackCamera(Camera):
    """A recording played back as if it were the live camera."""

    def __init__(self, settings: RecordingCamera) -> None:
        super().__init__()
        self.settings = settings
        self.path = Path(settings.path)
        self.name = f"recording {self.path.name}"
        self._pipeline: Any = None
        self._reader: FramesetReader | None = None
        self._playback: Any = None
        self._resume: threading.Thread | None = None
        self._sidecar: Sidecar | None = None

    def _open(self, timeout_s: float) -> None:
        if not self.path.is_file():
            raise CameraUnavailableError(f"recording {self.path} does not exist", source=self.name)
        if self.path.stat().st_size == 0:
            raise CorruptRecordingError(self.path, "empty file, not a RealSense recording")
        self._sidecar = read_sidecar(self.path)
        self._start()

    def _start(self) -> None:
        pipeline = rs.pipeline()
        config = rs.config()
        config.enable_device_from_file(str(self.path), repeat_playback=False)
        config.enable_all_streams()
        try:
            # Hold the file still while the pipeline starts its sensors one by one; otherwise
            # frames read before the last sensor starts are lost.
            resolved = config.resolve(rs.pipeline_wrapper(pipeline)).get_device().as_playback()
            resolved.set_real_time(self.settings.real_time)
            resolved.pause()
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise CorruptRecordingError(self.path, _short(str(exc))) from None
        playback = profile.get_device().as_playback()
        # resume() waits for the reading thread, which (not real time) waits for us to take
        # frames: resumed from the caller's thread this stalled 10 s on some opens.
        self._resume = threading.Thread(target=playback.resume, name="playback-resume", daemon=True)
        self._resume.start()
        streams = {s.stream_type() for s in profile.get_streams()}
        if not {rs.stream.depth, rs.stream.color} <= streams:
            pipeline.stop()
            raise CorruptRecordingError(self.path, "needs both a depth and a colour stream")
        sidecar = self._sidecar
        self._pipeline, self._playback = pipeline, playback
        self._reader = FramesetReader(
            pipeline,
            profile,
            T_camera_design=self._pose(),
            align=True,
            source=self.name,
            at_end=lambda: playback.current_status() == rs.playback_status.stopped,
            truth=sidecar.truth_for if sidecar is not None else None,
        )

    def _pose(self) -> list[list[float]]:
        if self._sidecar is not None:
            return self._sidecar.T_camera_design
        if self.settings.camera_json is not None:
            return read_camera_pose(self.settings.camera_json)
        return CameraInfo.model_validate({}).T_camera_design

    def _read(self, timeout_s: float) -> Frame:
        assert self._reader is not None
        try:
            return self._reader.next_frame(timeout_s)
        except EndOfStreamError:
            if not self.settings.loop:
                raise
        self._stop()
        self._start()
        return self._reader.next_frame(timeout_s)

    def _stop(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
        if self._resume is not None:
            self._resume.join(timeout=1.0)
        self._pipeline = self._reader = self._playback = self._resume = None

    def _close(self) -> None:
        self._stop()


def _short(message: str) -> str:
    """librealsense's reason, without the 'Failed to resolve request...' preamble."""
    reason = message.split("Reason:", 1)[-1].strip()
    return reason or message
