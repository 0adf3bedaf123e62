"""A librealsense software_device shaped like a D4xx: a z16 depth and an rgb8 colour sensor.

It is real librealsense, not a mock: the recorder writes it to .db3 files and the live
driver streams from it through `rs.pipeline` exactly as from a USB camera. Depth pushed into
it is already registered to colour (same intrinsics, identity extrinsics).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyrealsense2 as rs

from appliance.camera.frame import CameraInfo, Frame
from appliance.errors import BadInputError
from drivers.realsense.live import LazyContext

SOFTWARE_NAME = "Framewright software camera"


def rs_intrinsics(camera: CameraInfo) -> Any:
    """Pinhole rs.intrinsics (no distortion) from a CameraInfo."""
    intr = rs.intrinsics()
    intr.width, intr.height = camera.width, camera.height
    intr.fx, intr.fy, intr.ppx, intr.ppy = camera.fx, camera.fy, camera.cx, camera.cy
    intr.model = rs.distortion.none
    intr.coeffs = [0.0] * 5
    return intr


def _video_stream(kind: Any, fmt: Any, bpp: int, uid: int, camera: CameraInfo, fps: int) -> Any:
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid = kind, 0, uid
    vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = camera.width, camera.height, fps, bpp, fmt
    vs.intrinsics = rs_intrinsics(camera)
    return vs


class SoftwareCamera:
    """A software RealSense device fed with Frames; frames go to whoever streams it."""

    def __init__(self, camera: CameraInfo, *, fps: int = 30, serial: str = "FW-SOFTWARE-0") -> None:
        self.camera = camera
        self.fps = fps
        self.serial = serial
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, SOFTWARE_NAME)
        self.device.register_info(rs.camera_info.serial_number, serial)
        self.depth_sensor = self.device.add_sensor("Stereo Module")
        self.color_sensor = self.device.add_sensor("RGB Camera")
        self.depth_profile = self.depth_sensor.add_video_stream(
            _video_stream(rs.stream.depth, rs.format.z16, 2, 0, camera, fps), True
        ).as_video_stream_profile()
        self.color_profile = self.color_sensor.add_video_stream(
            _video_stream(rs.stream.color, rs.format.rgb8, 3, 1, camera, fps), True
        ).as_video_stream_profile()
        self.depth_sensor.add_read_only_option(rs.option.depth_units, float(camera.depth_scale))
        identity = rs.extrinsics()
        identity.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        identity.translation = [0.0, 0.0, 0.0]
        self.depth_profile.register_extrinsics_to(self.color_profile, identity)
        self.color_profile.register_extrinsics_to(self.depth_profile, identity)
        self._started = False

    def start(self) -> None:
        """Open and start both sensors with a sink that drops frames (used by the recorder)."""
        self.depth_sensor.open(self.depth_profile)
        self.color_sensor.open(self.color_profile)
        self.depth_sensor.start(lambda f: None)
        self.color_sensor.start(lambda f: None)
        self._started = True

    def stop(self) -> None:
        """Stop and close the sensors opened by start()."""
        if self._started:
            self._started = False
            for sensor in (self.depth_sensor, self.color_sensor):
                sensor.stop()
                sensor.close()

    def push(self, frame: Frame, frame_number: int, timestamp_ms: float) -> None:
        """Emit one colour + depth pair with the same frame number and timestamp."""
        cam = self.camera
        shape = (cam.height, cam.width)
        if frame.depth.shape != shape or frame.color.shape != (*shape, 3):
            raise BadInputError(
                frame.meta.get("path"),
                f"frame {frame_number} is {frame.color.shape[1]}x{frame.color.shape[0]},"
                f" the recording is {cam.width}x{cam.height}",
            )
        depth = np.ascontiguousarray(frame.depth, dtype=np.uint16)
        color = np.ascontiguousarray(frame.color, dtype=np.uint8)
        for sensor, profile, pixels, bpp in (
            (self.depth_sensor, self.depth_profile, depth, 2),
            (self.color_sensor, self.color_profile, color, 3),
        ):
            vf = rs.software_video_frame()
            vf.pixels = pixels
            vf.bpp = bpp
            vf.stride = cam.width * bpp
            vf.timestamp = float(timestamp_ms)
            vf.domain = rs.timestamp_domain.hardware_clock
            vf.frame_number = int(frame_number)
            vf.profile = profile
            if bpp == 2:
                vf.depth_units = float(cam.depth_scale)
            sensor.on_video_frame(vf)


class SoftwareDeviceProvider(LazyContext):
    """A DeviceProvider offering one SoftwareCamera that can be plugged in and pulled out.

    The live driver streams from it through rs.pipeline like from a USB camera; `unplug()`
    makes it vanish from `devices()` as a pulled cable does.
    """

    def __init__(self, camera: SoftwareCamera, *, plugged: bool = True) -> None:
        super().__init__()  # software devices are bound to pipelines with set_device
        self.camera = camera
        self.plugged = plugged

    def devices(self) -> list[Any]:
        """[the software device] while plugged in, else []."""
        return [self.camera.device] if self.plugged else []

    def plug(self) -> None:
        """Connect the device."""
        self.plugged = True

    def unplug(self) -> None:
        """Disconnect the device (it stops sending frames)."""
        self.plugged = False
