"""Small synthetic frames built in code for camera tests."""

from __future__ import annotations

import numpy as np

from appliance.camera.frame import CameraInfo, Frame

POSE = [[1.0, 0.0, 0.0, -3.05], [0.0, -1.0, 0.0, 1.25], [0.0, 0.0, -1.0, 3.8], [0.0, 0.0, 0.0, 1.0]]


def camera_info(width: int = 320, height: int = 240) -> CameraInfo:
    """Non-default intrinsics, so a round trip that drops them fails."""
    return CameraInfo(
        width=width, height=height, fx=width * 0.52, fy=width * 0.51, cx=width / 2 - 3.5,
        cy=height / 2 + 2.25, depth_scale=0.0005, T_camera_design=POSE,
    )


def frames(count: int, width: int = 320, height: int = 240, seed: int = 0) -> list[Frame]:
    """Random colour and full-range depth, one truth per frame."""
    rng = np.random.default_rng(seed)
    cam = camera_info(width, height)
    return [
        Frame(
            color=rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
            depth=rng.integers(0, 65536, (height, width), dtype=np.uint16),
            camera=cam,
            truth={"installed": [f"stud_{k}"]},
            index=k,
        )
        for k in range(count)
    ]
