"""Fake controller and gaze ports (no paper math) for tests of the core, and picklable
factories that run the core over the fake devices (:mod:`app.devices.fake_set`) in the
real-time process. Not the product's controller: the product's is built by
:mod:`app.system.build`."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from app.controller.intent import TrackingLoss
from app.devices.base import DeviceSet, GazeSample
from app.runtime.api import TunableParams
from app.runtime.ports import ZERO3, AssistResult, GazeResult, Vec3

# ---- fake ports -----------------------------------------------------------------------


@dataclass
class FakeAssist:
    """A stand-in for the assist controller: world = offset + scale * device; a spring
    of ``stiffness_n_per_m`` pulls the stylus toward the target (device frame, capped);
    the robot target is the stylus in world (no boundary). Not the paper's controller."""

    scale: float = 2.0
    offset_world_m: Vec3 = (0.0, 0.0, 0.3)
    stiffness_n_per_m: float = 100.0
    cap_n: float = 0.5
    fail: BaseException | None = None
    force_override: Vec3 | None = None
    params: TunableParams | None = None
    steps: int = 0
    resets: int = 0
    mapping: Callable[[Vec3], Vec3] | None = None  # device -> world; default scale+offset
    target_offset_m: dict = field(default_factory=lambda: {"grasping": 0.033, "cutting": 0.0})
    rendered_n: Vec3 = ZERO3  # the last force the core says it rendered

    def assist_target(self, surface_world_m: Vec3, *, camera_world_m: Vec3 | None = None) -> Vec3:
        task = self.params.task if self.params is not None else "grasping"
        o = self.target_offset_m.get(task, 0.0)
        return (surface_world_m[0], surface_world_m[1], surface_world_m[2] - o)

    def note_rendered(self, force_device_n: Vec3) -> None:
        self.rendered_n = tuple(force_device_n)

    def device_to_world(self, p_device_m: Vec3) -> Vec3:
        if self.mapping is not None:
            p = self.mapping(p_device_m)
            return (float(p[0]), float(p[1]), float(p[2]))
        o, k = self.offset_world_m, self.scale
        return (o[0] + k * p_device_m[0], o[1] + k * p_device_m[1], o[2] + k * p_device_m[2])

    def step(self, *, t_s, dt_s, stylus, target_world_m, confidence) -> AssistResult:
        if self.fail is not None:
            raise self.fail
        self.steps += 1
        p = self.device_to_world(stylus.pos_device_m)
        f = ZERO3
        if target_world_m is not None and confidence > 0.0:
            d = [(target_world_m[i] - p[i]) / self.scale for i in range(3)]
            f = tuple(self.stiffness_n_per_m * confidence * x for x in d)
            n = math.sqrt(sum(x * x for x in f))
            if n > self.cap_n:
                f = tuple(x * self.cap_n / n for x in f)
        if self.force_override is not None:
            f = self.force_override
        pr = self.params or TunableParams()
        b = (pr.bottom_radius_m, pr.height_m, pr.wall_angle_deg)
        return AssistResult(
            force_device_n=f,
            robot_target_world_m=p,
            stylus_world_m=p,
            proxy_world_m=p,
            guidance_force_world_n=tuple(x * self.scale for x in f),
            scaled_confidence=2.0 * confidence - 1.0,
            guidance_gain=max(0.0, min(1.0, 2.0 * confidence - 1.0)),
            boundary_set=b,
            boundary_rendered=b,
            approach_axis_world=(0.0, 0.0, 1.0),
        )

    def set_params(self, params: TunableParams) -> None:
        self.params = params

    def reset(self) -> None:
        self.resets += 1


class FakeGazePipeline:
    """A stand-in gaze path: screen px = image px; a fixation is declared after
    ``min_samples`` valid samples within ``radius_px`` and sets the target once (by
    deprojecting the depth patch's median with the camera's intrinsics/extrinsics);
    confidence ramps to ``confidence`` over ``ramp_samples`` fixation samples. Not the
    SPEC's filter nor its target rules; the tracking-loss rule is the real one
    (:class:`app.controller.intent.TrackingLoss`): an invalid sample keeps the last
    confidence until the loss lasts too long."""

    def __init__(
        self,
        *,
        min_samples: int = 5,
        radius_px: float = 20.0,
        confidence: float = 1.0,
        ramp_samples: int = 30,
        tracking_loss_s: float = 0.75,
    ) -> None:
        self.min_samples = min_samples
        self.radius_px = radius_px
        self.confidence = confidence
        self.ramp_samples = ramp_samples
        self.tracking_loss_s = tracking_loss_s
        self._loss = TrackingLoss(tracking_loss_s)
        self.reset()

    def reset(self) -> None:
        self._anchor: tuple[float, float] | None = None
        self._n = 0
        self._fixating = False
        self._last_c = 0.0
        self._target: Vec3 | None = None
        self._loss.reset()

    def tracking_lost(self, now_s: float) -> bool:
        return self._loss.lost_at(now_s)

    def push(self, s: GazeSample, *, camera, end_effector_px=None) -> GazeResult:
        if not s.valid:
            lost = self._loss.lost_at(s.t_s)
            c = 0.0 if lost else self._last_c
            return GazeResult(None, False, None, 0.5 + c / 2.0, c, None, lost, self._target)
        self._loss.valid_at(s.t_s)
        xy = (s.x_px, s.y_px)
        a = self._anchor
        if a is None or math.hypot(xy[0] - a[0], xy[1] - a[1]) > self.radius_px:
            self._anchor, self._n, self._fixating = xy, 1, False
        else:
            self._n += 1
        changed = missed = False
        if not self._fixating and self._n >= self.min_samples:
            self._fixating = True
            p = self._deproject(self._anchor, camera)
            if p is None:
                missed = True
            else:
                self._target, changed = p, True
        c = 0.0
        if self._fixating:
            c = self.confidence * min(1.0, (self._n - self.min_samples + 1) / self.ramp_samples)
        self._last_c = c
        return GazeResult(
            image_px=xy,
            fixating=self._fixating,
            fixation_image_px=self._anchor if self._fixating else None,
            p_intent=0.5 + c / 2.0,
            confidence=c,
            features=(0.0, 0.0, float(self._n)),
            tracking_lost=False,
            target_world_m=self._target,
            target_changed=changed,
            target_missed=missed,
        )

    @staticmethod
    def _deproject(uv: tuple[float, float], camera) -> Vec3 | None:
        u_px, v_px = uv
        patch = np.asarray(camera.depth_patch(u_px, v_px, 2), dtype=float)
        good = patch[patch > 0]
        if good.size == 0:
            return None
        z = float(np.median(good))
        k = camera.intrinsics
        p_cam = np.array([(u_px - k.cx_px) / k.fx_px * z, (v_px - k.cy_px) / k.fy_px * z, z, 1])
        p = np.asarray(camera.T_world_camera) @ p_cam
        return (float(p[0]), float(p[1]), float(p[2]))


# ---- picklable factories for the process runtime (tests, bench fallback) -------------


def fake_device_factory() -> DeviceSet:
    """Fake devices on the wall clock with a steady fixation (``start_runtime``)."""
    import time

    from app.devices.fake_set import make_fake_devices

    ds = make_fake_devices(time.monotonic)
    ds.gaze.fixate_px = (400.0, 300.0)
    return ds


def fake_core_factory(devices: DeviceSet, *, runtime_config, params, recorder):
    """A Core over ``devices`` with the fake assist and gaze ports."""
    from app.runtime.core import Core

    return Core(
        devices,
        runtime_config=runtime_config,
        params=params,
        assist=FakeAssist(),
        gaze_pipeline=FakeGazePipeline(),
        recorder=recorder,
    )


class FakeFrameRenderer:
    """``render(qpos)``: a grey image whose level encodes qpos[0] (tests)."""

    def render(self, qpos: np.ndarray, *, scene_seed: int | None = None) -> np.ndarray:
        img = np.zeros((48, 64, 3), np.uint8)
        img[...] = int(min(255.0, max(0.0, float(qpos[0]))))
        return img
