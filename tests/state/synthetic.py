"""Small synthetic inputs for state-synthesis tests: depth frames and Perception objects.

Built in code from the design footprints (with noise, missing and merged rectangles,
spurious ones, occlusion), so the tests do not depend on the renderer or perception.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from appliance.agents.geometric.geometry import project
from appliance.camera.frame import CameraInfo, Frame
from appliance.design.model import Design
from appliance.perception.model import ComponentEvidence, Perception, Rectangle

TABLE_M = 3.8


def centred_camera(design: Design) -> CameraInfo:
    """The default intrinsics, straight overhead at 3.8 m, the frame centred in the image."""
    x0, y0, x1, y1 = design.extent()
    cx_m, cy_m = (x0 + x1) / 2 * 0.0254, (y0 + y1) / 2 * 0.0254
    T = [[1, 0, 0, -cx_m], [0, -1, 0, cy_m], [0, 0, -1, TABLE_M], [0, 0, 0, 1]]
    return CameraInfo(T_camera_design=T)


def _fill(depth: np.ndarray, cam: CameraInfo, corners: np.ndarray, z_in: float) -> None:
    px = project(cam, corners, z_in)
    d_mm = int(round((TABLE_M - z_in * 0.0254) * 1000))
    cv2.fillPoly(depth, [np.round(px).astype(np.int32)], d_mm)


def scene_frame(design: Design, installed: set[str],
                leaning: list[tuple[np.ndarray, float, float]] | None = None,
                person: tuple[float, float, float] | None = None) -> Frame:
    """A depth frame of the installed members (lowest first), optional leaning boards
    (corners, z at the first end, z at the far end) and a person disc (x, y, radius in)."""
    cam = centred_camera(design)
    depth = np.full((cam.height, cam.width), int(TABLE_M * 1000), dtype=np.uint16)
    members = sorted((c for c in design.components if c.component_id in installed),
                     key=lambda c: c.geometry.z_range[1])
    for c in members:
        _fill(depth, cam, np.asarray(c.geometry.corners), c.geometry.z_range[1])
    for corners, z_a, z_b in leaning or []:
        a, b, width_vec = corners[0], corners[1], corners[3] - corners[0]
        if np.hypot(*width_vec) > np.hypot(*(b - a)):
            b, width_vec = corners[3], corners[1] - corners[0]
        for k in range(24):  # a board rising along its length, drawn in slices
            t0, t1 = k / 24, (k + 1) / 24
            z = z_a + (z_b - z_a) * (t0 + t1) / 2
            p0, p1 = a + (b - a) * t0, a + (b - a) * t1
            _fill(depth, cam, np.array([p0, p1, p1 + width_vec, p0 + width_vec]), z)
    if person is not None:
        x, y, r = person
        ring = np.array([[x + r * math.cos(t), y + r * math.sin(t)]
                         for t in np.linspace(0, 2 * math.pi, 24, endpoint=False)])
        _fill(depth, cam, ring, 60.0)
    color = np.full((cam.height, cam.width, 3), 90, dtype=np.uint8)
    return Frame(color=color, depth=depth, camera=cam)


def rect_from_corners(rid: str, corners: np.ndarray, height: float | None = 5.5) -> Rectangle:
    """A perception rectangle from 4 corners (design inches)."""
    (cx, cy), (w, h), ang = cv2.minAreaRect(np.asarray(corners, dtype=np.float32))
    length, width = max(w, h), min(w, h)
    angle = ang if w >= h else ang + 90.0
    box = cv2.boxPoints(((cx, cy), (w, h), ang))
    return Rectangle(id=rid, corners=box.tolist(), center=[cx, cy], size=[length, width],
                     orientation_deg=angle % 180.0, height_in=height, depth_coverage=0.9)


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Axis-aligned corners."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def synthetic_perception(design: Design, installed: set[str], rng: np.random.Generator,
                         jitter_in: float = 0.4, drop: float = 0.0,
                         occluded: dict[str, float] | None = None,
                         spurious: list[np.ndarray] | None = None,
                         evidence: bool = True) -> Perception:
    """Rectangles for installed, visible members (jittered, some dropped) plus evidence."""
    occluded = occluded or {}
    stacked_under = {c.component_id for c in design.components for o in design.components
                     if o.component_id in installed and o.component_id != c.component_id
                     and o.geometry.bounding_box == c.geometry.bounding_box
                     and o.geometry.z_range[0] >= c.geometry.z_range[1]}
    rects: list[Rectangle] = []
    for c in design.components:
        cid = c.component_id
        if cid not in installed or cid in stacked_under or occluded.get(cid, 0) > 0.7:
            continue
        if rng.random() < drop:
            continue
        corners = np.asarray(c.geometry.corners) + rng.normal(0, jitter_in, (1, 2))
        rects.append(rect_from_corners(f"P{len(rects)}", corners, c.geometry.z_range[1]))
    for corners in spurious or []:
        rects.append(rect_from_corners(f"P{len(rects)}", corners, None))
    order = rng.permutation(len(rects))
    rects = [rects[i].model_copy(update={"id": f"P{k}"}) for k, i in enumerate(order)]
    evs = []
    if evidence:
        for c in design.components:
            cid = c.component_id
            occ = occluded.get(cid, 0.0)
            if cid in stacked_under:
                occ = 1.0
            vis = 1.0 - occ
            top = float(rng.uniform(0.8, 0.97)) if cid in installed else float(rng.uniform(0, 0.08))
            evs.append(ComponentEvidence(component_id=cid, pixels=400, at_top=vis * top,
                                         at_table=vis * (1 - top), occluded=occ, no_depth=0.0,
                                         lumber_color=top))
    return Perception(design=design.frame_id, profile="indoor", rectangles=rects, evidence=evs)


def with_openings(design: Design) -> Design:
    """The provisional design with the SCM `opening` key the importer writes."""
    data = design.model_dump(mode="json")
    for comp in data["components"]:
        cid = comp["component_id"]
        comp["opening"] = "window_1" if cid.startswith("window_1_") else None
    return Design.model_validate(data)
