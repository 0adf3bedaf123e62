"""The synthetic workcell renderer: overhead RGB-D frames of a design in any assembly state."""

from __future__ import annotations

from appliance.sim.render.frame import render_frame, scene_camera

__all__ = ["render_frame", "scene_camera"]
