"""render_frame: design + installed set + SceneSpec -> a synthetic RGB-D Frame with truth."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import cv2
import numpy as np

from appliance.camera.frame import CameraInfo, Frame
from appliance.design.model import Design
from appliance.sim.render import clutter, objects, placement, sensor, shading, static
from appliance.sim.render.raster import Prim, Raster, View
from appliance.sim.scene import SceneSpec
from appliance.workcell import Workcell, camera_transform, load_workcell

TARP_COLORS = [(0.13, 0.30, 0.62), (0.20, 0.42, 0.22), (0.45, 0.47, 0.48), (0.55, 0.40, 0.22),
               (0.12, 0.22, 0.45), (0.62, 0.18, 0.14), (0.70, 0.70, 0.68)]


def scene_camera(design: Design, scene: SceneSpec, workcell: Workcell) -> CameraInfo:
    """Intrinsics from the workcell, the true pose from the scene: over the frame centre plus
    offset."""
    x0, y0, x1, y1 = (v * objects.INCH for v in design.extent())
    c = scene.camera
    target = ((x0 + x1) / 2 + c.offset[0], (y0 + y1) / 2 + c.offset[1])
    T = camera_transform(target, c.height_m, c.yaw_deg, c.tilt_deg, c.tilt_azimuth_deg)
    w = workcell.camera
    return CameraInfo(width=w.width, height=w.height, fx=w.fx, fy=w.fy, cx=w.cx, cy=w.cy,
                      depth_scale=w.depth_scale, T_camera_design=T.round(9).tolist())


def nominal_pose(design: Design, workcell: Workcell) -> np.ndarray:
    """A freshly mounted camera's assumed pose: the workcell's height, yaw and tilt over the
    frame's centre (3.8 m straight above it by default)."""
    x0, y0, x1, y1 = (v * objects.INCH for v in design.extent())
    w = workcell.camera
    return camera_transform(((x0 + x1) / 2, (y0 + y1) / 2), w.height_m, w.yaw_deg, w.tilt_deg,
                            w.tilt_azimuth_deg)


def reported_pose(design: Design, scene: SceneSpec, workcell: Workcell,
                  true_T: np.ndarray) -> np.ndarray:
    """The pose the frame carries in camera.json (scene.reported_pose)."""
    if scene.reported_pose == "nominal":
        return nominal_pose(design, workcell)
    if scene.reported_pose == "true":
        return true_T
    E = np.eye(4)
    E[:3, :3] = cv2.Rodrigues(np.radians(np.asarray(scene.pose_error.rotation_deg, float)))[0]
    E[:3, 3] = scene.pose_error.shift_m
    return E @ true_T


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

    env: list[Prim] = objects.environment(workcell, scene.setting, table_kind, rng, tarp_color)
    prims = list(env)
    placed = placement.place(design, scene.placement, np.random.default_rng([scene.seed, 6]))
    prims += objects.design_prims(design, installed_set, np.random.default_rng([scene.seed, 2]),
                                  tone, placed)
    cover_rng = np.random.default_rng([scene.seed, 8])
    for cover in scene.covers:
        prims += objects.marker_cover(workcell, cover.marker_id, cover.share, cover.kind, cover_rng)
    if scene.clutter:
        stack, fixed = clutter.scene_clutter(design, installed_set, workcell, scene.seed, tone)
        prims += stack + fixed
    people = clutter.people(scene.people, design, workcell, np.random.default_rng([scene.seed, 4]))
    prims += people
    prims += clutter.visitors(scene.visitors, workcell, np.random.default_rng([scene.seed, 9]))

    layer = static.static_layer(view, env)  # floor, table, markers: cached per scene
    raster = layer.raster.copy()
    for i in range(layer.count, len(prims)):
        raster.draw(i, prims[i])

    visible = _visible_shares(raster, prims, installed_set)
    world = static.world_points(view, raster.z)
    alb, spec = shading.albedo(raster, prims, world, start=layer.count, base=(layer.albedo, layer.spec))
    planes = cv2.split(alb)
    lit, glare = _light(scene, rng, view, raster, prims, world, spec, design)
    exposure = scene.light.exposure or float(rng.uniform(0.85, 1.15) if not outdoor else rng.uniform(0.95, 1.3))
    wb = np.array(scene.light.white_balance or (rng.normal(1.0, 0.025, 3) if not outdoor
                                                else rng.normal(1.0, 0.05, 3)), np.float32)
    linear = _shade(planes, lit)
    srng = np.random.default_rng([scene.seed, 5])
    color = sensor.color_pipeline(linear, srng, exposure, wb, scene.sensor_effects)
    dark = (planes[0] + planes[1] + planes[2]) < np.float32(3 * 0.12)
    true_z = np.where(np.isfinite(raster.z), raster.z, np.float32(0))
    depth = sensor.depth_pipeline(true_z, srng, cam.fx, scene.setting, cam.depth_scale,
                                  scene.sensor_effects, glare=glare, dark=dark,
                                  subpixel=scene.depth_subpixel_px)
    truth_ids = sorted(installed_set, key=design.ids().index)
    truth = {
        "installed": truth_ids,
        "setting": scene.setting,
        "clutter": scene.clutter,
        "people": scene.people,
        "visible": visible,
        "seed": scene.seed,
        "scene": scene.model_dump(mode="json"),
        "T_camera_design": cam.T().round(9).tolist(),
        "pose_source": scene.reported_pose,
        "markers_covered": sorted({c.marker_id for c in scene.covers}),
        "placement": {cid: placed[cid].truth() for cid in truth_ids},
        "misplaced": [cid for cid in truth_ids if placed[cid].misplaced],
        # every design member as the product should report it: a misplaced board lies on
        # the table (so it is in `installed`) but is not installed where it belongs
        "status": {cid: ("uninstalled" if cid not in installed_set else "misplaced"
                         if placed[cid].misplaced else "installed") for cid in design.ids()},
    }
    shown = reported_pose(design, scene, workcell, cam.T())
    cam = cam.model_copy(update={"T_camera_design": shown.round(9).tolist()})
    return Frame(color=color, depth=depth, camera=cam, truth=truth,
                 meta={"true_depth_m": true_z, "ids": raster.ids})


def _visible_shares(raster: Raster, prims: list[Prim], installed: set[str]) -> dict[str, float]:
    """Visible share of each installed member's top face (occlusion and image border); a
    member drawn in pieces (bowed) counts its pieces together, weighted by their pixels."""
    seen: dict[str, float] = {}
    total: dict[str, float] = {}
    for pid, prim in enumerate(prims):
        if prim.top and prim.component in installed:
            weight = float(raster.covers[pid][0]) if pid in raster.covers else 0.0
            share = min(raster.visible_share(pid), 1.0)
            cid = prim.component
            seen[cid] = seen.get(cid, 0.0) + share * max(weight, 1e-9)
            total[cid] = total.get(cid, 0.0) + max(weight, 1e-9)
    return {cid: round(seen[cid] / total[cid], 4) for cid in seen}


Lighting = tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray | None]


def _light(scene: SceneSpec, rng: np.random.Generator, view: View, raster: Raster,
           prims: list[Prim], world: shading.Planes, spec: np.ndarray,
           design: Design) -> tuple[Lighting, np.ndarray | None]:
    """Light as (constant colour, field, field colour, additive highlight) and the glare mask.

    Pixel colour c is albedo_c * (constant_c + field * field_colour_c) + highlight * field_colour_c.
    """
    assert raster.n is not None
    valid = np.isfinite(raster.z)
    x0, y0, x1, y1 = (v * objects.INCH for v in design.extent())
    focus = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    X, Y, Zw = world
    nx, ny, nz = raster.n
    L = scene.light
    if scene.setting == "indoor":
        lamps = L.lamps or int(rng.integers(2, 5))
        warm = rng.uniform(-1, 1)
        lamp_col = np.array([1.0 + 0.06 * warm, 1.0, 1.0 - 0.10 * warm], np.float32)
        ambient = float(rng.uniform(0.25, 0.4))
        irradiance = np.full(X.shape, np.float32(ambient), np.float32)
        for k in range(lamps):
            pos = focus + np.array([rng.uniform(-3.5, 3.5), rng.uniform(-2.0, 2.0), rng.uniform(4.2, 6.0)])
            light = shading.Light(pos, lamp_col, float(rng.uniform(0.6, 1.0)) * 1.1 / lamps ** 0.5,
                                  softness_px=float(rng.uniform(4, 9)))
            term = _lamp_term(pos, X, Y, Zw, nx, ny, nz)  # n.l / dist^3 (n.l clipped at 0)
            if k < 2:  # the two nearest lamps cast the visible soft shadows
                sh = _half_res_shadow(light, prims, world, valid, focus, 256, tops_only=True)
                sh *= np.float32(0.65)
                sh += np.float32(0.35)
                term *= sh
            # fall-off (pos_z / dist)^2 times n.l / dist, as for a small lamp at pos
            cv2.scaleAdd(term, float(light.strength * pos[2] ** 2), irradiance, dst=irradiance)
        return (np.zeros(3, np.float32), irradiance, lamp_col, None), None
    az = np.radians(L.sun_azimuth_deg if L.sun_azimuth_deg is not None else rng.uniform(-180, 180))
    el = np.radians(L.sun_elevation_deg if L.sun_elevation_deg is not None else rng.uniform(35, 75))
    cloud = L.cloud if L.cloud is not None else float(rng.beta(0.8, 1.6))
    sun_dir = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    sun_col = np.array([1.0, 0.97, 0.9], np.float32) * np.float32(1.0 - 0.15 * cloud)
    sky = np.array([0.85, 0.92, 1.08], np.float32)
    light = shading.Light(focus + 60.0 * sun_dir, sun_col, 1.0, softness_px=0.8 + 2.0 * cloud)
    sh = _half_res_shadow(light, prims, world, valid, focus, 900)
    ndl = _ndot(nx, ny, nz, sun_dir)
    np.clip(ndl, 0, 1, out=ndl)
    cloudmap = _cloud_shadow(rng, world, cloud)
    direct = ndl
    direct *= sh
    if cloudmap is not None:
        direct *= cloudmap
    direct *= np.float32(1.05 * (1.0 - 0.75 * cloud))
    hx, hy, hz = static.half_vectors(view, sun_dir)
    nh = nx * hx
    nh += ny * hy
    nh += nz * hz
    np.clip(nh, 0, 1, out=nh)
    glint = cv2.pow(nh, 60)
    glint *= spec
    glint *= sh
    glint *= np.float32((1.0 - cloud) * float(rng.uniform(1.5, 4.0)))
    glare = glint > 0.5
    return ((0.3 + 0.25 * cloud) * sky, direct, sun_col, glint), glare


def _shade(albedo: Sequence[np.ndarray], lit: Lighting) -> list[np.ndarray]:
    """Linear radiance planes (R, G, B) from albedo planes and the lighting terms."""
    const, field, col, add = lit
    out = []
    for c, a in enumerate(albedo):
        if field is not None:
            t = field * col[c]
            if const[c]:
                t += const[c]
        else:
            t = np.full(a.shape, const[c], np.float32)
        t *= a
        if add is not None:
            cv2.scaleAdd(add, float(col[c]), t, dst=t)
        out.append(t)
    return out


def _ndot(nx: np.ndarray, ny: np.ndarray, nz: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Per-pixel n . d for a constant direction d."""
    out = nx * np.float32(d[0])
    cv2.scaleAdd(ny, float(d[1]), out, dst=out)
    cv2.scaleAdd(nz, float(d[2]), out, dst=out)
    return out


def _lamp_term(pos: np.ndarray, X: np.ndarray, Y: np.ndarray, Z: np.ndarray, nx: np.ndarray,
               ny: np.ndarray, nz: np.ndarray) -> np.ndarray:
    """max(n . (pos - P), 0) / |pos - P|^3 per pixel (float32)."""
    dx = np.subtract(np.float32(pos[0]), X)
    dy = np.subtract(np.float32(pos[1]), Y)
    dz = np.subtract(np.float32(pos[2]), Z)
    nd = nx * dx
    nd += ny * dy
    nd += nz * dz
    np.maximum(nd, 0, out=nd)
    np.multiply(dx, dx, out=dx)
    dx += np.multiply(dy, dy, out=dy)
    dx += np.multiply(dz, dz, out=dz)
    dist = cv2.sqrt(dx)
    dist *= dx
    dist += np.float32(1e-6)
    np.divide(nd, dist, out=nd)
    return nd


def _half_res_shadow(light: shading.Light, prims: list[Prim], world: shading.Planes, valid: np.ndarray,
                     focus: np.ndarray, res: int, tops_only: bool = False) -> np.ndarray:
    """Shadow factor computed on every other pixel and upsampled (shadows are smooth anyway)."""
    h, w = valid.shape
    light.softness_px /= 2
    half = (world[0][::2, ::2], world[1][::2, ::2], world[2][::2, ::2])
    sh = shading.shadow_factor(light, prims, half, valid[::2, ::2], focus, 12.0, res, tops_only)
    return cv2.resize(sh, (w, h), interpolation=cv2.INTER_LINEAR)


def _cloud_shadow(rng: np.random.Generator, world: shading.Planes, cloud: float) -> np.ndarray | None:
    """Soft moving cloud shadows on the ground (low-frequency pattern over design x, y); None = none."""
    if cloud < 0.15:
        return None
    g: np.ndarray = rng.standard_normal((6, 6)).astype(np.float32)
    g = cv2.resize(g, (64, 64), interpolation=cv2.INTER_CUBIC)
    k = np.float32(63 / 24)
    u = world[0] * k
    u += np.float32(6 * 63 / 24)
    v = world[1] * k
    v += np.float32(6 * 63 / 24)
    m = cv2.remap(g, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    np.clip(m, 0, 1, out=m)
    m *= np.float32(-0.6 * cloud)
    m += np.float32(1.0)
    return np.clip(m, 0.3, 1.0, out=m)
