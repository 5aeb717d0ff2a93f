"""Simulated RGB-D camera (simulation): Kinect-like 640x480 colour + depth.

Intrinsics and extrinsics come from the model's camera (``fovy``, pose), so the
gaze-to-3D path is exercised for real. ``depth_patch`` (the control path) casts one
ray per pixel of the patch with ``mj_ray`` (about a microsecond each), never renders.
``read_color``/``read_depth`` render offscreen with ``mujoco.Renderer`` (MUJOCO_GL=egl,
shadows off) for display only; when no GL context can be made, depth falls back to
``mj_multiRay`` over the image and colour to the geoms' colours under the rays.

Camera frame (OpenCV): x right, y down, z forward, metres. Depth is along z.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from app.config.offscreen import release_current_context, render_and_release  # noqa: E402
from app.devices.base import CameraIntrinsics, DeviceDisconnected  # noqa: E402
from app.devices.reads import SyncDepthReads  # noqa: E402
from app.sim import layout, mjcf_names  # noqa: E402

# MuJoCo camera frame (x right, y up, looks along -z) -> OpenCV camera frame
_R_MJCAM_CV = np.diag([1.0, -1.0, -1.0])
MAX_DEPTH_M = 8.0  # Kinect-like range; farther (or nothing hit) is invalid (0)
# pixel rays kept (a whole 640x480 image's would be ~25 MB; gaze visits a few thousand)
_RAY_CACHE_MAX = 50_000


def intrinsics_from_model(model: mujoco.MjModel, cam_id: int, width_px: int, height_px: int):
    """Pinhole intrinsics of a MuJoCo camera (square pixels, centred principal point)."""
    fovy = math.radians(float(model.cam_fovy[cam_id]))
    fy = 0.5 * height_px / math.tan(0.5 * fovy)
    return CameraIntrinsics(
        width_px=width_px,
        height_px=height_px,
        fx_px=fy,
        fy_px=fy,
        cx_px=width_px / 2.0,
        cy_px=height_px / 2.0,
    )


class SimDepthCamera(SyncDepthReads):
    """The scene's depth camera as an :class:`app.devices.base.DepthCamera`.

    ``data`` is the live simulation state (shared with the world); reads see it as it
    is now.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        camera_name: str = mjcf_names.CAMERA_NAME,
        width_px: int = layout.CAMERA_WIDTH_PX,
        height_px: int = layout.CAMERA_HEIGHT_PX,
    ) -> None:
        self.model, self.data = model, data
        self.cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if self.cam_id < 0:
            raise ValueError(f"camera {camera_name!r} not in the model")
        self.intrinsics = intrinsics_from_model(model, self.cam_id, width_px, height_px)
        self._connected = False
        self._renderer: mujoco.Renderer | None = None
        self._gl_failed = False
        self._geomid = np.array([-1], np.int32)
        self._dist = np.zeros(1)
        # the camera is fixed to the world: pose from the model's camera definition
        d = mujoco.MjData(model)
        mujoco.mj_kinematics(model, d)
        mujoco.mj_camlight(model, d)
        R_world_mj = d.cam_xmat[self.cam_id].reshape(3, 3).copy()
        T = np.eye(4)
        T[:3, :3] = R_world_mj @ _R_MJCAM_CV
        T[:3, 3] = d.cam_xpos[self.cam_id]
        self.T_world_camera = T
        self._R = T[:3, :3].copy()
        self._t = T[:3, 3].copy()
        # the robot's own geoms are excluded from nothing: the camera sees the arm too
        self._ray_group = None
        self._ray_cache: dict[tuple[float, float], np.ndarray] = {}

    def rebind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Point this camera at a new model/data (a world reset to another layout); the
        camera's pose and intrinsics are the scene's and do not change."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.model, self.data = model, data

    # ---- lifecycle -----------------------------------------------------------------
    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False
        if self._renderer is not None:
            try:
                self._renderer.close()
            finally:
                self._renderer = None

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _check(self) -> None:
        if not self._connected:
            raise DeviceDisconnected("simulated depth camera is not connected")

    # ---- geometry ------------------------------------------------------------------
    def pixel_ray_world(self, u_px: float, v_px: float) -> np.ndarray:
        """Unit direction (world frame) of the ray through image pixel (u, v)."""
        k = self.intrinsics
        d_cam = np.array([(u_px - k.cx_px) / k.fx_px, (v_px - k.cy_px) / k.fy_px, 1.0])
        d = self._R @ d_cam
        return d / np.linalg.norm(d)

    def project(self, p_world_m) -> tuple[float, float, float]:
        """World point -> (u_px, v_px, depth_m) in this camera (depth <= 0: behind)."""
        p = self._R.T @ (np.asarray(p_world_m, float) - self._t)
        k = self.intrinsics
        if p[2] <= 1e-9:
            return (math.nan, math.nan, float(p[2]))
        return (
            float(k.fx_px * p[0] / p[2] + k.cx_px),
            float(k.fy_px * p[1] / p[2] + k.cy_px),
            float(p[2]),
        )

    def _ray_vec(self, u_px: float, v_px: float) -> np.ndarray:
        """World direction of the ray through (u, v) with unit depth (z = 1 in the camera
        frame). The camera is fixed, so pixel centres' rays (what ``depth_patch`` casts,
        at every gaze sample) are computed once and kept; the same expression either way."""
        key = (u_px, v_px)
        vec = self._ray_cache.get(key)
        if vec is None:
            k = self.intrinsics
            dx, dy = (u_px - k.cx_px) / k.fx_px, (v_px - k.cy_px) / k.fy_px
            vec = self._R @ np.array([dx, dy, 1.0])
            if len(self._ray_cache) < _RAY_CACHE_MAX:
                self._ray_cache[key] = vec
        return vec

    def ray_depth(self, u_px: float, v_px: float) -> float:
        """Depth (m, along the optical axis) of the first surface under (u, v); 0 if none."""
        vec = self._ray_vec(u_px, v_px)  # z component 1 in the camera frame
        dist = mujoco.mj_ray(self.model, self.data, self._t, vec, None, 1, -1, self._geomid)
        if dist < 0 or dist > MAX_DEPTH_M:
            return 0.0
        return float(dist)  # vec has unit depth, so the ray parameter is the depth

    def reads_now(self) -> float:
        return float(self.data.time)  # the simulation's time

    def depth_patch(self, u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray:
        """Depths (m, 0 = invalid) of the pixels within ``radius_px`` of (u, v)."""
        self._check()
        if not (math.isfinite(u_px) and math.isfinite(v_px)):
            raise ValueError(f"depth_patch: pixel ({u_px}, {v_px}) is not finite")
        if radius_px < 0:
            raise ValueError(f"depth_patch: radius_px must be >= 0, got {radius_px}")
        k = self.intrinsics
        w, h = k.width_px, k.height_px
        out = []
        r = int(radius_px)
        uc, vc = round(u_px), round(v_px)
        ray = mujoco.mj_ray
        m, d, origin, geomid = self.model, self.data, self._t, self._geomid
        for dv in range(-r, r + 1):
            for du in range(-r, r + 1):
                if du * du + dv * dv > r * r:
                    continue
                u, v = uc + du, vc + dv
                if 0 <= u < w and 0 <= v < h:
                    # ray_depth, inlined (about 13 rays at each gaze sample)
                    dist = ray(m, d, origin, self._ray_vec(u + 0.5, v + 0.5), None, 1, -1, geomid)
                    out.append(0.0 if dist < 0 or dist > MAX_DEPTH_M else float(dist))
                else:
                    out.append(0.0)
        return np.asarray(out, dtype=np.float32)

    # ---- full frames (display only) -------------------------------------------------
    def _get_renderer(self) -> mujoco.Renderer | None:
        if self._renderer is None and not self._gl_failed:
            try:
                k = self.intrinsics
                self._renderer = mujoco.Renderer(self.model, k.height_px, k.width_px)
                release_current_context()  # made current here; any thread may close it
            except Exception:  # noqa: BLE001 - no GL here: use the ray-cast fallback
                self._gl_failed = True
        return self._renderer

    def read_color(self) -> np.ndarray:
        """Colour image HxWx3 uint8 (simulation)."""
        self._check()
        r = self._get_renderer()
        if r is None:
            return self.raycast_frame()[1]
        r.disable_depth_rendering()
        r.update_scene(self.data, camera=self.cam_id)
        return render_and_release(r)  # closable from any thread (a reset on the tick thread)

    def read_depth(self) -> np.ndarray:
        """Depth image HxW float32, metres along the optical axis, 0 = invalid."""
        self._check()
        r = self._get_renderer()
        if r is None:
            return self.raycast_frame()[0]
        r.enable_depth_rendering()
        r.update_scene(self.data, camera=self.cam_id)
        z = render_and_release(r).astype(np.float32)  # depth along the optical axis
        r.disable_depth_rendering()
        z[(z <= 0) | (z > MAX_DEPTH_M)] = 0.0
        return z

    def raycast_frame(self, *, step_px: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Depth and flat-colour images by ``mj_multiRay`` (the no-GL fallback)."""
        k = self.intrinsics
        us = np.arange(k.width_px, step=step_px) + 0.5
        vs = np.arange(k.height_px, step=step_px) + 0.5
        uu, vv = np.meshgrid(us, vs)
        d_cam = np.stack(
            [(uu - k.cx_px) / k.fx_px, (vv - k.cy_px) / k.fy_px, np.ones_like(uu)], axis=-1
        )
        vec = (d_cam.reshape(-1, 3) @ self._R.T).reshape(-1)
        n = uu.size
        geomid = np.zeros(n, np.int32)
        dist = np.zeros(n)
        mujoco.mj_multiRay(
            self.model, self.data, self._t, vec, None, 1, -1, geomid, dist, None, n, MAX_DEPTH_M
        )
        depth = np.where((dist > 0) & (geomid >= 0), dist, 0.0).astype(np.float32)
        rgba = np.where(geomid[:, None] >= 0, self.model.geom_rgba[np.maximum(geomid, 0)], 0.0)
        color = (np.clip(rgba[:, :3], 0, 1) * 255).astype(np.uint8)
        h, w = vs.size, us.size
        return depth.reshape(h, w), color.reshape(h, w, 3)
