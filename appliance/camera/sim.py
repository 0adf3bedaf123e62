"""The simulator as a camera: renders the design with whatever `installed_source()` says is built."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from appliance.camera.base import Camera
from appliance.camera.errors import CameraUnavailableError
from appliance.camera.frame import Frame
from appliance.camera.settings import SimCamera

InstalledSource = Callable[[], Iterable[str]]


class SimulatedCamera(Camera):
    """Each read() renders one frame of the synthetic workcell (appliance.sim.render)."""

    def __init__(
        self,
        settings: SimCamera,
        *,
        design: Any = None,
        installed_source: InstalledSource | None = None,
        workcell: Any = None,
    ) -> None:
        super().__init__()
        self.settings = settings
        self.name = f"sim {settings.setting}"
        self.design = design
        self.installed_source: InstalledSource = installed_source or (lambda: ())
        self.workcell = workcell
        self._render: Callable[..., Frame] | None = None
        self._scene: Any = None
        self._visitor: Any = None
        self._count = 0

    def _open(self, timeout_s: float) -> None:
        if self.design is None:
            raise CameraUnavailableError("the simulated camera needs a design", source=self.name)
        from appliance.sim.render import render_frame
        from appliance.sim.scene import SceneSpec, Visitor

        s = self.settings
        # One fixed scene (table, light, camera pose) for the whole stream, as on a real site.
        self._scene = SceneSpec.model_validate(
            {"setting": s.setting, "clutter": s.clutter, "people": int(s.people), "seed": s.seed,
             "reported_pose": "nominal",  # the frames carry the nominal pose; the box solves it
             # crew error within the tolerance; no slips: nobody in the simulation would set
             # a slipped board right, and the loop holds a misplaced board until one does
             "placement": {"crew": s.placement == "crew", "slip_share": 0.0}}
        )
        if self.workcell is None:
            from appliance.workcell import load_workcell

            self.workcell = load_workcell()
        self._render = render_frame
        self._visitor = Visitor
        self._count = 0

    def _read(self, timeout_s: float) -> Frame:
        assert self._render is not None
        installed = sorted(set(self.installed_source()))
        here = [self._visitor(at_in=v.at_in, side=v.side) for v in self.settings.visits
                if v.arrive <= self._count < v.leave][:4]  # the timeline's crew at this frame
        scene = self._scene.model_copy(update={"visitors": here}) if here else self._scene
        frame = self._render(self.design, installed, scene, self.workcell)
        frame.index = self._count
        frame.timestamp = time.time()
        frame.meta.update(frame_number=self._count, installed=installed, visitors=len(here))
        self._count += 1
        return frame

    def _close(self) -> None:
        self._render = None
