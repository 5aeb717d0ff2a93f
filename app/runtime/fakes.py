"""Small fake devices and fake controller/gaze ports, for tests and for running the
runtime before (or without) the simulation. Everything here is labelled fake: a
DeviceSet from :func:`make_fake_devices` has ``simulated=True`` and
``extras["fake"] = True``.

The fakes are scriptable: tests set ``haptic.pos_device_m``, ``haptic.stale_by_s``,
``haptic.fail``, queue gaze samples with ``gaze.feed(...)``, and read what the core wrote
(``haptic.forces``, ``robot.commands``, ``robot.holds``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from app.devices.base import (
    CameraIntrinsics,
    DeviceDisconnected,
    DeviceSet,
    GazeSample,
    RobotCommand,
    RobotState,
    StylusSample,
)
from app.runtime.api import TunableParams
from app.runtime.ports import ZERO3, AssistResult, GazeResult, Vec3


class FakeClock:
    """A settable clock shared by the fake devices (seconds)."""

    def __init__(self, t_s: float = 0.0) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


class _Conn:
    def __init__(self) -> None:
        self._connected = False

    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected


class FakeHaptic(_Conn):
    """A stylus at ``pos_device_m``; records every force written."""

    def __init__(self, clock: Callable[[], float]) -> None:
        super().__init__()
        self.clock = clock
        self.pos_device_m: Vec3 = (0.0, 0.0, 0.0)
        self.button_close = False
        self.stale_by_s = 0.0  # sample timestamps lag the clock by this much
        self.fail: BaseException | None = None  # raised by read() when set
        self.forces: list[Vec3] = []
        self.max_forces_kept = 10_000

    def read(self) -> StylusSample:
        if self.fail is not None:
            raise self.fail
        if not self._connected:
            raise DeviceDisconnected("fake haptic not connected")
        return StylusSample(
            t_s=self.clock() - self.stale_by_s,
            pos_device_m=self.pos_device_m,
            vel_device_m_s=ZERO3,
            button_close=self.button_close,
        )

    def write_force(self, force_device_n: Vec3) -> None:
        if len(self.forces) >= self.max_forces_kept:
            del self.forces[: self.max_forces_kept // 2]
        self.forces.append(tuple(force_device_n))

    @property
    def last_force(self) -> Vec3 | None:
        return self.forces[-1] if self.forces else None


class FakeGaze(_Conn):
    """A tracker whose samples are queued by the test (``feed``) or produced by ``fixate``
    (a steady gaze on a screen point at ``rate_hz``)."""

    def __init__(self, clock: Callable[[], float], *, rate_hz: float = 60.0) -> None:
        super().__init__()
        self.clock = clock
        self.rate_hz = rate_hz
        self.screen_width_px = 640
        self.screen_height_px = 480
        self._queue: list[GazeSample] = []
        self.fixate_px: tuple[float, float] | None = None  # auto-generate while set
        self.fixate_until_s: float | None = None  # after this the auto samples are lost
        self._next_auto_t_s: float | None = None
        self.fail: BaseException | None = None

    def feed(self, *samples: GazeSample) -> None:
        self._queue.extend(samples)

    def read_new(self) -> list[GazeSample]:
        if self.fail is not None:
            raise self.fail
        now = self.clock()
        if self.fixate_px is not None:
            if self._next_auto_t_s is None:
                self._next_auto_t_s = now
            while self._next_auto_t_s <= now:
                x, y = self.fixate_px
                t = self._next_auto_t_s
                if self.fixate_until_s is not None and t > self.fixate_until_s:
                    self._queue.append(GazeSample(t, math.nan, math.nan, False, False))
                else:
                    self._queue.append(GazeSample(t_s=t, x_px=x, y_px=y))
                self._next_auto_t_s += 1.0 / self.rate_hz
        else:
            self._next_auto_t_s = None
        out, self._queue = self._queue, []
        return out


class FakeCamera(_Conn):
    """A camera looking straight down from 1 m above the world origin over a flat table
    at z = 0 (depth 1 m everywhere unless ``depth_m`` is changed; 0 = invalid)."""

    def __init__(self) -> None:
        super().__init__()
        self.intrinsics = CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)
        # camera x right, y down, z forward(= world -z); rows are camera axes in world
        T = np.eye(4)
        T[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
        T[:3, 3] = (0.0, 0.0, 1.0)
        self.T_world_camera = T
        self.depth_m = 1.0

    def depth_patch(self, u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray:
        n = 2 * radius_px + 1
        return np.full((n, n), self.depth_m, dtype=np.float32)

    def read_color(self) -> np.ndarray:
        return np.zeros((self.intrinsics.height_px, self.intrinsics.width_px, 3), np.uint8)

    def read_depth(self) -> np.ndarray:
        k = self.intrinsics
        return np.full((k.height_px, k.width_px), self.depth_m, dtype=np.float32)


class FakeRobot(_Conn):
    """An arm that reaches each commanded position at once; records commands/holds."""

    def __init__(self, clock: Callable[[], float]) -> None:
        super().__init__()
        self.clock = clock
        self.tool_pos_world_m: Vec3 = (0.0, 0.0, 0.3)
        self.gripper_closed = False
        self.holding = False
        self.commands: list[RobotCommand] = []
        self.holds = 0

    def command(self, cmd: RobotCommand) -> None:
        self.holding = False
        self.commands.append(cmd)
        self.tool_pos_world_m = tuple(cmd.tool_pos_world_m)
        self.gripper_closed = cmd.gripper_closed

    def hold(self) -> None:
        self.holding = True
        self.holds += 1

    def read_state(self) -> RobotState:
        return RobotState(
            t_s=self.clock(),
            tool_pos_world_m=self.tool_pos_world_m,
            gripper_closed=self.gripper_closed,
            holding=self.holding,
        )


class FakeWorld:
    """Counts lockstep steps; ``qpos`` is a small vector that moves with time."""

    def __init__(self) -> None:
        self.t_s = 0.0
        self.steps = 0
        self.resets: list[int | None] = []
        self.fail: BaseException | None = None

    def step(self, dt_s: float) -> None:
        if self.fail is not None:
            raise self.fail
        self.t_s += dt_s
        self.steps += 1

    def reset(self, *, seed: int | None = None) -> None:
        self.resets.append(seed)
        self.t_s = 0.0

    def qpos(self) -> np.ndarray:
        return np.array([self.t_s, math.sin(self.t_s), 0.0, 0.0, 0.0, 0.0])


class FakeOperatorInput:
    """``extras["operator_input"]`` of the fake set: with kind ``"person"`` the mouse
    (image px; the fake camera's image is the fake screen) is the tracker's steady
    gaze until ``gaze_timeout_s`` after the last position, stylus steps move
    ``haptic.pos_device_m`` (clamped to +-``half_extent_m``), ``close`` is the button.
    With ``"simulated"`` the test's script drives the fakes; person-only input is
    ignored (counted in ``ignored_inputs``)."""

    def __init__(
        self,
        haptic: FakeHaptic,
        gaze: FakeGaze,
        *,
        gaze_timeout_s: float = 0.5,
        half_extent_m: Vec3 = (0.08, 0.06, 0.035),
    ) -> None:
        self.haptic, self.gaze = haptic, gaze
        self.kind = "simulated"
        self.gaze_timeout_s = gaze_timeout_s
        self.half_extent_m = half_extent_m
        self.ignored_inputs = 0
        self._scripted_fixate: tuple[float, float] | None = None

    def set_kind(self, kind: str) -> None:
        if kind not in ("simulated", "person"):
            raise ValueError(f"operator kind {kind!r}: expected 'simulated' or 'person'")
        if kind == self.kind:
            return
        g = self.gaze
        if kind == "person":
            self._scripted_fixate = g.fixate_px
            g.fixate_px, g.fixate_until_s = None, None
        else:
            g.fixate_px, g.fixate_until_s = self._scripted_fixate, None
        self.kind = kind

    def apply(self, cmd) -> None:
        person = self.kind == "person"
        if cmd.gaze_x_px is not None and cmd.gaze_y_px is not None and person:
            self.gaze.fixate_px = (float(cmd.gaze_x_px), float(cmd.gaze_y_px))
            self.gaze.fixate_until_s = self.gaze.clock() + self.gaze_timeout_s
        if cmd.stylus_delta_device_m is None and cmd.close is None:
            return
        if not person:
            self.ignored_inputs += 1
            return
        if cmd.stylus_delta_device_m is not None:
            p, d, he = self.haptic.pos_device_m, cmd.stylus_delta_device_m, self.half_extent_m
            self.haptic.pos_device_m = tuple(
                min(max(float(p[i]) + float(d[i]), -he[i]), he[i]) for i in range(3)
            )
        if cmd.close is not None:
            self.haptic.button_close = bool(cmd.close)


def make_fake_devices(clock: Callable[[], float], *, world: bool = True) -> DeviceSet:
    """A connected fake DeviceSet on ``clock`` (labelled simulated and fake), with a
    :class:`FakeOperatorInput` as ``extras["operator_input"]``."""
    haptic, gaze = FakeHaptic(clock), FakeGaze(clock)
    ds = DeviceSet(
        haptic=haptic,
        gaze=gaze,
        camera=FakeCamera(),
        robot=FakeRobot(clock),
        simulated=True,
        extras={"fake": True, "operator_input": FakeOperatorInput(haptic, gaze)},
    )
    if world:
        ds.extras["world"] = FakeWorld()
    for d in ds.all():
        d.connect()
    return ds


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
    """A stand-in gaze pipeline: screen px = image px; a fixation is declared after
    ``min_samples`` valid samples within ``radius_px``; confidence ramps to
    ``confidence`` over ``ramp_samples`` fixation samples; target by deprojecting the
    depth patch's median with the camera's intrinsics/extrinsics. Not the SPEC's filter."""

    def __init__(
        self,
        *,
        min_samples: int = 5,
        radius_px: float = 20.0,
        confidence: float = 1.0,
        ramp_samples: int = 30,
    ) -> None:
        self.min_samples = min_samples
        self.radius_px = radius_px
        self.confidence = confidence
        self.ramp_samples = ramp_samples
        self.reset()

    def reset(self) -> None:
        self._anchor: tuple[float, float] | None = None
        self._n = 0
        self._fixating = False

    def push(self, s: GazeSample) -> GazeResult:
        if not s.valid:
            return GazeResult(None, False, None, False, 0.0, 0.0, None, True)
        xy = (s.x_px, s.y_px)
        a = self._anchor
        if a is None or math.hypot(xy[0] - a[0], xy[1] - a[1]) > self.radius_px:
            self._anchor, self._n, self._fixating = xy, 1, False
        else:
            self._n += 1
        new = False
        if not self._fixating and self._n >= self.min_samples:
            self._fixating, new = True, True
        c = 0.0
        if self._fixating:
            c = self.confidence * min(1.0, (self._n - self.min_samples + 1) / self.ramp_samples)
        return GazeResult(
            image_px=xy,
            fixating=self._fixating,
            fixation_image_px=self._anchor if self._fixating else None,
            new_fixation=new,
            p_intent=0.5 + c / 2.0,
            confidence=c,
            features=(0.0, 0.0, float(self._n)),
            tracking_lost=False,
        )

    def target_world_m(self, u_px, v_px, *, camera, end_effector_px) -> Vec3 | None:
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

    def render(self, qpos: np.ndarray) -> np.ndarray:
        img = np.zeros((48, 64, 3), np.uint8)
        img[...] = int(min(255.0, max(0.0, float(qpos[0]))))
        return img
