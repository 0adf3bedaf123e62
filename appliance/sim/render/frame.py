"""render_frame: design + installed set + SceneSpec -> a synthetic RGB-D Frame with truth."""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np

from appliance.camera.frame import CameraInfo, Frame
from appliance.design.model import Design
from appliance.sim.render import clutter, objects, sensor, shading
from appliance.sim.render.raster import Prim, Raster, View
from appliance.sim.scene import SceneSpec
from appliance.workcell import Workcell, camera_transform, load_workcell

TARP_COLORS = [(0.13, 0.30, 0.62), (0.20, 0.42, 0.22), (0.45, 0.47, 0.48), (0.55, 0.40, 0.22),
               (0.12, 0.22, 0.45), (0.62, 0.18, 0.14), (0.70, 0.70, 0.68)]


def scene_camera(design: Design, scene: SceneSpec, workcell: Workcell) -> CameraInfo:
    """Intrinsics from the workcell, pose from the scene: over the frame centre plus offset."""
    x0, y0, x1, y1 = (v * objects.INCH for v in design.extent())
    c = scene.camera
    target = ((x0 + x1) / 2 + c.offset[0], (y0 + y1) / 2 + c.offset[1])
    T = camera_transform(target, c.height_m, c.yaw_deg, c.tilt_deg, c.tilt_azimuth_deg)
    w = workcell.camera
    return CameraInfo(width=w.width, height=w.height, fx=w.fx, fy=w.fy, cx=w.cx, cy=w.cy,
                      depth_scale=w.depth_scale, T_camera_design=T.round(9).tolist())


def render_frame(design: Design, installed: Iterable[str], scene: SceneSpec,
                 workcell: Workcell | None = None) -> Frame:
    """Render one overhead RGB-D frame of ``design`` with ``installed`` members in place."""
    workcell = workcell or load_workcell()
    installed_set = set(installed)
    unknown = installed_set - set(design.ids())
    if unknown:
        raise ValueError(f"unknown component ids: {sorted(unknown)}")
    rng = np.random.default_rng([scene.seed, 1])
    cam = scene_camera(design, scene, workcell)
    view = View(cam.K(), cam.T(), cam.width, cam.height)
    outdoor = scene.setting == "outdoor"
    table_kind = scene.table or ("tarp" if outdoor else str(rng.choice(["plywood", "plywood", "steel"])))
    tarp_color = np.array(scene.tarp_color or TARP_COLORS[int(rng.integers(len(TARP_COLORS)))])
    tone = scene.lumber_tone if scene.lumber_tone is not None else float(rng.uniform(-0.8, 0.8))

    prims: list[Prim] = objects.environment(workcell, scene.setting, table_kind, rng, tarp_color)
    prims += objects.design_prims(design, installed_set, np.random.default_rng([scene.seed, 2]), tone)
    crng = np.random.default_rng([scene.seed, 3])
    if scene.clutter:
        uninstalled = [c for c in design.components if c.component_id not in installed_set]
        prims += clutter.side_stack(uninstalled, workcell, crng, tone)
        prims += clutter.tools_and_offcuts(design, installed_set, workcell, crng, tone)
        prims += clutter.cobots(workcell, crng)
    people = clutter.people(scene.people, design, workcell, np.random.default_rng([scene.seed, 4]))
    prims += people

    raster = Raster(view)
    for i, prim in enumerate(prims):
        raster.draw(i, prim)

    visible = _visible_shares(raster, prims, installed_set)
    world = _world_points(view, raster.z)
    alb, spec = shading.albedo(raster, prims, world)
    lit, glare = _light(scene, rng, view, raster, prims, world, spec, design)
    linear = alb * lit[0] + lit[1]
    exposure = scene.light.exposure or float(rng.uniform(0.85, 1.15) if not outdoor else rng.uniform(0.95, 1.3))
    wb = np.array(scene.light.white_balance or (rng.normal(1.0, 0.025, 3) if not outdoor
                                                else rng.normal(1.0, 0.05, 3)), np.float32)
    srng = np.random.default_rng([scene.seed, 5])
    color = sensor.color_pipeline(linear, srng, exposure, wb, scene.sensor_effects)
    lum = alb.mean(axis=2)
    depth = sensor.depth_pipeline(raster.z, srng, cam.fx, scene.setting, cam.depth_scale,
                                  scene.sensor_effects, glare=glare, dark=lum < 0.12)
    truth = {
        "installed": sorted(installed_set, key=design.ids().index),
        "setting": scene.setting,
        "clutter": scene.clutter,
        "people": scene.people,
        "visible": visible,
        "seed": scene.seed,
        "scene": scene.model_dump(mode="json"),
    }
    return Frame(color=color, depth=depth, camera=cam, truth=truth,
                 meta={"true_depth_m": np.where(np.isfinite(raster.z), raster.z, 0).astype(np.float32),
                       "ids": raster.ids})


def _visible_shares(raster: Raster, prims: list[Prim], installed: set[str]) -> dict[str, float]:
    """Visible share of each installed member's top face (occlusion and image border)."""
    out: dict[str, float] = {}
    for pid, prim in enumerate(prims):
        if prim.top and prim.component in installed:
            out[prim.component] = round(min(raster.visible_share(pid), 1.0), 4)
    return out


def _world_points(view: View, z: np.ndarray) -> np.ndarray:
    """World point (H, W, 3) of every pixel (float32)."""
    zf = np.where(np.isfinite(z), z, 50.0).astype(np.float32)
    pc = np.empty(z.shape + (3,), np.float32)
    pc[..., 0] = view.rx[None, :] * zf
    pc[..., 1] = view.ry[:, None] * zf
    pc[..., 2] = zf
    return shading.transform(pc, view.R.T, -view.R.T @ view.t)


def _light(scene: SceneSpec, rng: np.random.Generator, view: View, raster: Raster,
           prims: list[Prim], world: np.ndarray, spec: np.ndarray,
           design: Design) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray | None]:
    """Irradiance (multiplier, additive highlight) per pixel and the glare mask outdoors."""
    n_world = shading.transform(raster.n, view.R.T)  # normals are stored in camera frame
    valid = np.isfinite(raster.z)
    x0, y0, x1, y1 = (v * objects.INCH for v in design.extent())
    focus = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    h, w = raster.z.shape
    mult = np.zeros((h, w, 3), np.float32)
    add = np.zeros((h, w, 3), np.float32)
    L = scene.light
    if scene.setting == "indoor":
        lamps = L.lamps or int(rng.integers(2, 5))
        warm = rng.uniform(-1, 1)
        lamp_col = np.array([1.0 + 0.06 * warm, 1.0, 1.0 - 0.10 * warm], np.float32)
        ambient = float(rng.uniform(0.25, 0.4))
        mult += ambient * lamp_col
        for k in range(lamps):
            pos = focus + np.array([rng.uniform(-3.5, 3.5), rng.uniform(-2.0, 2.0), rng.uniform(4.2, 6.0)])
            light = shading.Light(pos, lamp_col, float(rng.uniform(0.6, 1.0)) * 1.1 / lamps ** 0.5,
                                  softness_px=float(rng.uniform(4, 9)))
            d = pos.astype(np.float32) - world
            dist = np.sqrt(_dot(d, d))
            ndl = np.clip(_dot(n_world, d) / (dist + 1e-6), 0, 1)
            fall = (pos[2] ** 2) / (dist ** 2 + 1e-6)
            if k < 2:  # the two nearest lamps cast the visible soft shadows
                sh = _half_res_shadow(light, prims, world, valid, focus, 256, tops_only=True)
            else:
                sh = np.ones_like(ndl)
            mult += (light.strength * ndl * fall * (0.35 + 0.65 * sh))[..., None] * lamp_col
        return (mult, add), None
    az = np.radians(L.sun_azimuth_deg if L.sun_azimuth_deg is not None else rng.uniform(-180, 180))
    el = np.radians(L.sun_elevation_deg if L.sun_elevation_deg is not None else rng.uniform(35, 75))
    cloud = L.cloud if L.cloud is not None else float(rng.beta(0.8, 1.6))
    sun_dir = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    sun_col = np.array([1.0, 0.97, 0.9], np.float32) * (1.0 - 0.15 * cloud)
    sky = np.array([0.85, 0.92, 1.08], np.float32)
    light = shading.Light(focus + 60.0 * sun_dir, sun_col, 1.0, softness_px=0.8 + 2.0 * cloud)
    sh = _half_res_shadow(light, prims, world, valid, focus, 900)
    ndl = np.clip(n_world @ sun_dir.astype(np.float32), 0, 1)
    cloudmap = _cloud_shadow(rng, world, cloud)
    direct = 1.05 * (1.0 - 0.75 * cloud) * ndl * sh * cloudmap
    mult += (0.3 + 0.25 * cloud) * sky + direct[..., None] * sun_col
    to_cam = view.centre_world.astype(np.float32) - world
    to_cam /= np.sqrt(_dot(to_cam, to_cam))[..., None] + 1e-6
    half = to_cam + sun_dir.astype(np.float32)
    nh = np.clip(_dot(n_world, half) / (np.sqrt(_dot(half, half)) + 1e-6), 0, 1)
    glint = spec * (nh ** 60) * sh * (1.0 - cloud) * float(rng.uniform(1.5, 4.0))
    add += glint[..., None] * sun_col
    glare = glint > 0.5
    return (mult, add), glare


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel dot product of two (H, W, 3) arrays."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _half_res_shadow(light: shading.Light, prims: list[Prim], world: np.ndarray, valid: np.ndarray,
                     focus: np.ndarray, res: int, tops_only: bool = False) -> np.ndarray:
    """Shadow factor computed on every other pixel and upsampled (shadows are smooth anyway)."""
    h, w = valid.shape
    light.softness_px /= 2
    sh = shading.shadow_factor(light, prims, world[::2, ::2], valid[::2, ::2], focus, 12.0, res,
                               tops_only)
    return cv2.resize(sh, (w, h), interpolation=cv2.INTER_LINEAR)


def _cloud_shadow(rng: np.random.Generator, world: np.ndarray, cloud: float) -> np.ndarray:
    """Soft moving cloud shadows on the ground (low-frequency pattern over design x, y)."""
    if cloud < 0.15:
        return np.ones(world.shape[:2], np.float32)
    g = rng.standard_normal((6, 6)).astype(np.float32)
    g = cv2.resize(g, (64, 64), interpolation=cv2.INTER_CUBIC)
    u = ((world[..., 0] + 6) / 24 * 63).astype(np.float32)
    v = ((world[..., 1] + 6) / 24 * 63).astype(np.float32)
    m = cv2.remap(g, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return np.clip(1.0 - cloud * 0.6 * (m > 0.3 * 0).astype(np.float32) * np.clip(m, 0, 1), 0.3, 1.0)
