"""Write Frames to a RealSense recording (.db3) with librealsense's software_device + recorder.

The file is a genuine librealsense recording: `config.enable_device_from_file` plays it back
through the same pipeline code a USB camera uses. T_camera_design and per-frame truth go to
the `FILE.db3.json` sidecar (appliance.camera.recording).
"""

from __future__ import annotations

import gc
from collections.abc import Iterable
from dataclasses import dataclass
from itertools import chain
from pathlib import Path

import pyrealsense2 as rs

from appliance.camera.frame import Frame
from appliance.camera.recording import Sidecar, SidecarFrame, sequence, write_sidecar
from appliance.errors import BadInputError
from drivers.realsense.software import SoftwareCamera


@dataclass(frozen=True)
class RecordingSummary:
    """What was written."""

    path: Path
    sidecar: Path
    frames: int
    width: int
    height: int
    bytes: int

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready form."""
        return {
            "path": str(self.path), "sidecar": str(self.sidecar), "frames": self.frames,
            "width": self.width, "height": self.height, "bytes": self.bytes,
        }


def record_frames(
    frames: Iterable[Frame],
    out: str | Path,
    *,
    fps: int = 30,
    source: str = "",
    compress: bool = False,
) -> RecordingSummary:
    """Record every frame to `out` (.db3) and write its sidecar; returns a summary."""
    out = Path(out)
    if out.suffix != ".db3":
        raise BadInputError(out, "a recording must be a .db3 file")
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in (out, out.with_name(out.name + ".json")):
        stale.unlink(missing_ok=True)
    iterator = iter(sequence(frames, fps))
    first = next(iterator, None)
    if first is None:
        raise BadInputError(source or None, "no frames to record")
    camera_info = first[0].camera
    software = SoftwareCamera(camera_info, fps=fps, serial="FW-RECORDER-0")
    # Uncompressed: librealsense's frame compression costs ~0.1 s per 1280x720 frame to
    # decode on playback (below the 30 fps target on one core); disk is cheap.
    recorder = rs.recorder(str(out), software.device, compress)
    written: list[SidecarFrame] = []
    software.start()
    try:
        for frame, number, stamp in chain([first], iterator):
            if frame.camera.model_dump(exclude={"T_camera_design"}) != camera_info.model_dump(
                exclude={"T_camera_design"}
            ):
                raise BadInputError(
                    frame.meta.get("path"), "intrinsics differ from the first frame's"
                )
            software.push(frame, number, stamp)
            written.append(SidecarFrame(frame_number=number, timestamp_ms=stamp, truth=frame.truth))
    finally:
        software.stop()
        recorder.pause()
        del recorder
        gc.collect()  # the recorder closes the .db3 when its last reference goes
    sidecar = write_sidecar(
        out,
        Sidecar(T_camera_design=camera_info.T_camera_design, fps=fps, source=source, frames=written),
    )
    return RecordingSummary(
        out, sidecar, len(written), camera_info.width, camera_info.height, out.stat().st_size
    )
