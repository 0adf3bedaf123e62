"""The one frame path shared by the live camera and recordings: frameset -> Frame.

A started `rs.pipeline` (USB device, software device or a .db3 played back with
`config.enable_device_from_file`) is read here: post-processing filters, `rs.align` of depth
to colour, intrinsics and depth scale into CameraInfo form, and only *new* colour/depth pairs
(never a frameset that reuses a frame already returned).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pyrealsense2 as rs

from appliance.camera.errors import CameraTimeoutError, EndOfStreamError
from appliance.camera.frame import CameraInfo, Frame

FILTER_ORDER = ("decimation", "spatial", "temporal", "hole_filling")
POLL_MS = 50


def _f32(value: float) -> float:
    """The shortest decimal that round-trips librealsense's float32 (640.0, 0.001)."""
    return float(str(np.float32(value)))


def _same_pinhole(a: Any, b: Any) -> bool:
    return (a.width, a.height, a.fx, a.fy, a.ppx, a.ppy) == (b.width, b.height, b.fx, b.fy, b.ppx, b.ppy)


def _identity(ext: Any) -> bool:
    return bool(
        np.allclose(np.asarray(ext.rotation), np.eye(3).ravel(), atol=1e-6)
        and np.allclose(np.asarray(ext.translation), 0.0, atol=1e-6)
    )


def build_filters(names: list[str]) -> list[Any]:
    """librealsense post-processing blocks in the recommended order (disparity for smoothing)."""
    wanted = set(names)
    blocks: list[Any] = []
    if "decimation" in wanted:
        blocks.append(rs.decimation_filter())
    smoothing = [n for n in ("spatial", "temporal") if n in wanted]
    if smoothing:
        blocks.append(rs.disparity_transform(True))
        blocks.extend(rs.spatial_filter() if n == "spatial" else rs.temporal_filter() for n in smoothing)
        blocks.append(rs.disparity_transform(False))
    if "hole_filling" in wanted:
        blocks.append(rs.hole_filling_filter())
    return blocks


class FramesetReader:
    """Turns a started pipeline's framesets into Frames (filters, align, CameraInfo)."""

    def __init__(
        self,
        pipeline: Any,
        profile: Any,
        *,
        T_camera_design: list[list[float]],
        align: bool = True,
        filters: list[str] | None = None,
        source: str = "realsense",
        at_end: Callable[[], bool] | None = None,
        truth: Callable[[int], dict[str, Any] | None] | None = None,
    ) -> None:
        self.pipeline = pipeline
        self.source = source
        self.T_camera_design = T_camera_design
        self.filters = build_filters(filters or [])
        self.at_end = at_end
        self.truth = truth
        device = profile.get_device()
        self.depth_scale = _f32(device.first_depth_sensor().get_depth_scale())
        depth_p = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        color_p = profile.get_stream(rs.stream.color).as_video_stream_profile()
        self.fps = max(color_p.fps(), depth_p.fps(), 1)
        self.registered = self._registered(depth_p, color_p)
        self.aligner = rs.align(rs.stream.color) if align and not self.registered else None
        self.last_pair: tuple[tuple[int, float], tuple[int, float]] | None = None

    @staticmethod
    def _registered(depth_p: Any, color_p: Any) -> bool:
        """Depth already in colour's pixels: same pinhole and identity extrinsics."""
        if not _same_pinhole(depth_p.get_intrinsics(), color_p.get_intrinsics()):
            return False
        try:
            return _identity(depth_p.get_extrinsics_to(color_p))
        except RuntimeError:
            return True  # no extrinsics recorded: nothing to align with anyway

    def next_frame(self, timeout_s: float) -> Frame:
        """The next new colour/depth pair; CameraTimeoutError or EndOfStreamError otherwise."""
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            remaining_ms = int((deadline - time.monotonic()) * 1000)
            ok, frames = self.pipeline.try_wait_for_frames(max(1, min(POLL_MS, remaining_ms)))
            if ok:
                frame = self._convert(frames)
                if frame is not None:
                    return frame
                continue
            if self.at_end is not None and self.at_end():
                raise EndOfStreamError("the recording has no more frames", source=self.source)
            if time.monotonic() >= deadline:
                raise CameraTimeoutError(f"no new frame within {timeout_s:g} s", source=self.source)

    def _convert(self, frames: Any) -> Frame | None:
        depth, color = frames.get_depth_frame(), frames.get_color_frame()
        if not depth or not color:
            return None
        d_key = (depth.get_frame_number(), depth.get_timestamp())
        c_key = (color.get_frame_number(), color.get_timestamp())
        if self.last_pair is not None and (d_key == self.last_pair[0] or c_key == self.last_pair[1]):
            return None  # the aggregator re-sent a frame we already returned
        same_clock = depth.get_frame_timestamp_domain() == color.get_frame_timestamp_domain()
        if same_clock and abs(d_key[1] - c_key[1]) > 500.0 / self.fps:
            return None  # depth and colour from different captures
        self.last_pair = (d_key, c_key)
        processed = frames
        for block in self.filters:
            processed = block.process(processed)
        processed = processed.as_frameset()
        if self.aligner is not None:
            processed = self.aligner.process(processed)
        depth_out, color_out = processed.get_depth_frame(), processed.get_color_frame()
        color_np = np.asanyarray(color_out.get_data())
        if color.get_profile().format() == rs.format.bgr8:
            color_np = color_np[:, :, ::-1]
        color_np = np.ascontiguousarray(color_np).copy()
        depth_np = np.asanyarray(depth_out.get_data()).copy()
        if depth_np.shape != color_np.shape[:2]:  # decimated depth without align
            import cv2

            depth_np = cv2.resize(depth_np, color_np.shape[1::-1], interpolation=cv2.INTER_NEAREST)
        intr = color_out.get_profile().as_video_stream_profile().get_intrinsics()
        camera = CameraInfo(
            width=intr.width, height=intr.height, fx=_f32(intr.fx), fy=_f32(intr.fy),
            cx=_f32(intr.ppx), cy=_f32(intr.ppy), depth_scale=self.depth_scale,
            T_camera_design=self.T_camera_design,
        )
        number = int(c_key[0])
        return Frame(
            color=color_np,
            depth=depth_np,
            camera=camera,
            truth=self.truth(number) if self.truth else None,
            timestamp=c_key[1] / 1000.0,
            index=number,
            meta={
                "source": self.source,
                "frame_number": number,
                "depth_frame_number": int(d_key[0]),
                "device_timestamp_ms": c_key[1],
                "timestamp_domain": str(color.get_frame_timestamp_domain()),
                "aligned": self.aligner is not None,
            },
        )
