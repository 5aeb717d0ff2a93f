"""A stand-in :class:`~app.runtime.api.RuntimeHandle` for console development and tests.

It is *not* the simulation: it produces plausible moving data (a gaze that fixates
targets in turn, a confidence that rises during a fixation, a tool that reaches toward
the target) and applies every command the console can send, with the same semantics as
the real core (SPEC section 7: adjustment by confidence, rate-limited rendering, new
target starts with H = 0; e-stop zeroes the force). Everything it publishes is marked
``simulated=True`` and ``extra["source"] = "fake"``.

Its scene is a small MJCF of its own (table, stand, ball, a three-axis gantry tool), so
the scene mirror has a model to show when ``app.sim.scene`` is not available.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from app.controller.adjust import BoundaryAdjust, adjust_boundary, scaled_confidence
from app.controller.boundary import BoundaryParams
from app.gaze.target import project_world_to_image
from app.runtime.api import (
    Command,
    CountAttempt,
    EStop,
    LoopStats,
    MarkOutcome,
    OperatorInput,
    ParamSchema,
    Rearm,
    ResetTrial,
    SetOperator,
    SetParams,
    Snapshot,
    StartTrial,
    StopTrial,
    TunableParams,
)
from app.runtime.params import default_schema

FAKE_SCENE_XML = """
<mujoco model="gazeguide-fake">
  <visual><headlight ambient="0.5 0.5 0.5"/></visual>
  <worldbody>
    <light pos="0.5 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.1" rgba="0.25 0.27 0.3 1"/>
    <geom name="table" type="box" pos="0.5 0 0.35" size="0.4 0.5 0.02" rgba="0.55 0.4 0.25 1"/>
    <geom name="stand" type="cylinder" pos="0.55 0.05 0.40" size="0.03 0.03"
          rgba="0.7 0.7 0.75 1"/>
    <geom name="obstacle_a" type="box" pos="0.45 -0.15 0.42" size="0.03 0.03 0.05"
          rgba="0.2 0.4 0.8 1"/>
    <geom name="obstacle_b" type="box" pos="0.65 0.2 0.42" size="0.03 0.03 0.05"
          rgba="0.2 0.4 0.8 1"/>
    <geom name="base" type="cylinder" pos="0 0 0.4" size="0.06 0.05" rgba="0.15 0.15 0.15 1"/>
    <body name="ball" pos="0.55 0.05 0.465">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.033" rgba="0.8 0.9 0.2 1"/>
    </body>
    <body name="tool" pos="0 0 0">
      <joint name="tx" type="slide" axis="1 0 0"/>
      <joint name="ty" type="slide" axis="0 1 0"/>
      <joint name="tz" type="slide" axis="0 0 1"/>
      <geom name="tool_shaft" type="capsule" fromto="0 0 0.03 0 0 0.25" size="0.012"
            rgba="0.85 0.85 0.9 1"/>
      <geom name="finger_l" type="box" pos="0.02 0 0.015" size="0.004 0.01 0.02"
            rgba="0.3 0.3 0.3 1"/>
      <geom name="finger_r" type="box" pos="-0.02 0 0.015" size="0.004 0.01 0.02"
            rgba="0.3 0.3 0.3 1"/>
    </body>
    <camera name="scene_camera" pos="0.5 -0.75 0.95" xyaxes="1 0 0 0 0.6 0.8" fovy="55"/>
  </worldbody>
</mujoco>
"""

# Fake camera: pinhole looking at the table from the front and above (world frame).
CAMERA_SIZE_PX = (640, 480)


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def adjusted_boundary(params: TunableParams, sci: float) -> dict[str, float]:
    """SPEC 7, by the controller's own ``adjust_boundary``: the initial boundary moved by
    sci * max_adjust, clamped to the paper's ranges."""
    b = adjust_boundary(
        BoundaryParams(
            bottom_radius_m=params.bottom_radius_m,
            height_m=params.height_m,
            wall_angle_deg=params.wall_angle_deg,
        ),
        sci if params.intent_adjusted else 0.0,
        max_adjust=BoundaryAdjust(
            bottom_radius_m=params.max_adjust_bottom_radius_m,
            height_m=params.max_adjust_height_m,
            wall_angle_deg=params.max_adjust_wall_angle_deg,
        ),
    )
    return {
        "bottom_radius_m": b.bottom_radius_m,
        "height_m": b.height_m,
        "wall_angle_deg": b.wall_angle_deg,
    }


class FakeCamera:
    """Pinhole camera of the fake scene (OpenCV frame: x right, y down, z forward)."""

    def __init__(self) -> None:
        self.width_px, self.height_px = CAMERA_SIZE_PX
        fovy = math.radians(55.0)
        self.fy_px = self.fx_px = 0.5 * self.height_px / math.tan(fovy / 2)
        self.cx_px, self.cy_px = self.width_px / 2, self.height_px / 2
        # MuJoCo camera: x right, y up, looks along -z; xyaxes gives x and y in world.
        x = np.array([1.0, 0.0, 0.0])
        y = np.array([0.0, 0.6, 0.8])
        z_mj = np.cross(x, y)
        r_world_cv = np.column_stack([x, -y, -z_mj])  # OpenCV axes in world
        self.T_world_camera = np.eye(4)
        self.T_world_camera[:3, :3] = r_world_cv
        self.T_world_camera[:3, 3] = (0.5, -0.75, 0.95)

    def project(self, p_world_m) -> tuple[float, float] | None:
        """Image px of a world point, or None behind the camera."""
        return project_world_to_image(p_world_m, self, self.T_world_camera)


class FakeRuntime:
    """Implements ``RuntimeHandle`` with a 100 Hz thread of plausible data.

    ``seed`` fixes the random targets and noise; ``retarget=False`` keeps the target on
    the ball. Thread-safe; ``close()`` is bounded and
    idempotent.
    """

    TARGETS_WORLD_M = (
        (0.55, 0.05, 0.465),  # the ball on its stand
        (0.45, -0.15, 0.47),
        (0.65, 0.2, 0.47),
        (0.4, 0.15, 0.38),
    )

    def __init__(self, *, seed: int = 0, rate_hz: float = 100.0, retarget: bool = True) -> None:
        self._retarget = retarget  # False: the target stays on the ball (tests)
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._schema = default_schema()
        self._params = self._schema.initial("grasping")
        self._commands: list[Command] = []
        self._stop = threading.Event()
        self._rate_hz = rate_hz
        self._camera = FakeCamera()
        self._t0 = time.monotonic()
        self._tick = 0
        self._last_t = 0.0
        self._state = _FakeState()
        self._snapshot = self._build_snapshot(0.0)
        self._thread = threading.Thread(target=self._run, name="fake-runtime", daemon=True)
        self._thread.start()

    # ---- RuntimeHandle --------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        with self._lock:
            return self._snapshot

    def param_schema(self) -> ParamSchema:
        return self._schema

    def params(self) -> TunableParams:
        with self._lock:
            return self._params

    def submit(self, command: Command) -> None:
        with self._lock:
            self._commands.append(command)

    def camera_frame(self) -> tuple[float, np.ndarray] | None:
        return None  # the console renders its own mirror of the fake scene

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)

    # ---- the fake loop --------------------------------------------------------------

    @property
    def camera(self) -> FakeCamera:
        return self._camera

    def _run(self) -> None:
        period = 1.0 / self._rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            with self._lock:
                cmds, self._commands = self._commands, []
            for c in cmds:
                self._apply(c)
            t = time.monotonic() - self._t0
            # the real elapsed time, so the rate limits hold against t_s even when ticks
            # bunch up after a late one
            self._step(t, min(max(t - self._last_t, 0.0), 0.1))
            self._last_t = t
            snap = self._build_snapshot(t)
            with self._lock:
                self._snapshot = snap
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.monotonic()

    def _apply(self, c: Command) -> None:
        s = self._state
        if isinstance(c, SetParams):
            new = self._schema.apply(self._params, c.update)
            with self._lock:
                self._params = new
        elif isinstance(c, StartTrial):
            if not s.estop:
                s.trial_state, s.trial_number = "running", s.trial_number + 1
                s.trial_start_t, s.attempts, s.failure_reason = time.monotonic(), 0, None
                s.trial_end_elapsed = None
        elif isinstance(c, StopTrial):
            if s.trial_state == "running":
                self._end_trial("stopped")
        elif isinstance(c, ResetTrial):
            s.trial_state, s.attempts, s.failure_reason = "idle", 0, None
            s.trial_start_t, s.trial_end_elapsed = None, None
        elif isinstance(c, MarkOutcome):
            self._end_trial("succeeded" if c.success else "failed")
            s.failure_reason = None if c.success else (c.reason or "marked by supervisor")
        elif isinstance(c, CountAttempt):
            s.attempts += 1
        elif isinstance(c, EStop):
            s.estop = True
            if s.trial_state == "running":
                self._end_trial("stopped")
        elif isinstance(c, Rearm):
            s.estop = False
        elif isinstance(c, SetOperator):
            s.operator_kind = c.kind
        elif isinstance(c, OperatorInput):
            now = time.monotonic()
            if c.gaze_x_px is not None and c.gaze_y_px is not None:
                s.operator_gaze_px = (float(c.gaze_x_px), float(c.gaze_y_px))
                s.operator_gaze_until = now + 1.0
            if c.stylus_delta_device_m is not None and not s.estop:
                d = np.asarray(c.stylus_delta_device_m, dtype=float)
                # device frame (x right, y up, z toward operator) -> world (x fwd, y left, z up)
                s.stylus = s.stylus + np.array([-d[2], -d[0], d[1]])
                s.operator_stylus_until = now + 2.0

    def _end_trial(self, state: str) -> None:
        s = self._state
        if s.trial_start_t is not None and s.trial_end_elapsed is None:
            s.trial_end_elapsed = time.monotonic() - s.trial_start_t
        s.trial_state = state

    def _step(self, t: float, dt: float) -> None:
        s, p = self._state, self._params
        rng = self._rng
        now = time.monotonic()
        if self._retarget and t >= s.next_target_t:  # the operator picks a new target
            s.target_idx = int(rng.integers(len(self.TARGETS_WORLD_M)))
            s.target = np.asarray(self.TARGETS_WORLD_M[s.target_idx])
            s.fixation_start_t = t
            s.next_target_t = t + float(rng.uniform(4.0, 7.0))
            s.rendered["height_m"] = 0.0  # a new target starts with H = 0
        # gaze: fixation on the target's projection with noise; the operator's mouse wins
        if now < s.operator_gaze_until:
            gaze = s.operator_gaze_px
        else:
            proj = self._camera.project(s.target)
            gaze = (
                None
                if proj is None
                else (proj[0] + float(rng.normal(0, 3.0)), proj[1] + float(rng.normal(0, 3.0)))
            )
        s.gaze = gaze
        # confidence rises during a fixation, with a slow wobble
        fix = t - s.fixation_start_t
        s.p_intent = _clamp(0.5 + 0.5 * (1 - math.exp(-fix / 1.5)) - 0.08 * math.sin(t), 0, 1)
        ci = 0.0 if s.p_intent < 0.5 else 2.0 * (s.p_intent - 0.5)
        s.ci = ci
        s.sci = scaled_confidence(ci, p.threshold)
        s.boundary_set = adjusted_boundary(p, s.sci)
        if p.mode != "boundary":
            s.boundary_set["height_m"] = 0.0
        # rate-limited rendering: S, H 5 cm/s, theta 50 deg/s
        for key, rate in (("bottom_radius_m", 0.05), ("height_m", 0.05), ("wall_angle_deg", 50)):
            cur, want = s.rendered[key], s.boundary_set[key]
            step = rate * dt
            s.rendered[key] = cur + _clamp(want - cur, -step, step)
        # stylus: the simulated hand reaches toward a point above the target
        if not s.estop and now >= s.operator_stylus_until:
            goal = s.target + np.array([0.0, 0.0, 0.02 + 0.06 * (1 + math.sin(0.7 * t)) / 2])
            s.stylus = s.stylus + (goal - s.stylus) * min(1.0, 1.2 * dt)
        s.proxy = s.stylus.copy()
        # guidance: pull toward the target, gain clamp(sci, 0, 1), capped
        gain = _clamp(s.sci, 0.0, 1.0) if p.intent_adjusted else 1.0
        s.gain = gain if p.mode == "guidance" else 0.0
        delta = s.target - s.stylus
        dist = float(np.linalg.norm(delta))
        sigma_m = 0.1
        mag = (
            p.guidance_force_cap_n
            * gain
            * (dist / sigma_m)
            * math.exp(-0.5 * (dist / sigma_m) ** 2)
            / math.exp(-0.5)
        )
        f = np.zeros(3) if dist < 1e-9 else delta / dist * mag
        if p.mode != "guidance":  # the fake renders no boundary force
            f = np.zeros(3)
        if s.estop:
            f = np.zeros(3)
        s.force_world = f
        if not s.estop:
            s.tool = s.tool + (s.proxy - s.tool) * min(1.0, 8.0 * dt)

    def _build_snapshot(self, t: float) -> Snapshot:
        s, p = self._state, self._params
        f = s.force_world
        period_ms = 1000.0 / self._rate_hz
        elapsed = 0.0 if s.trial_start_t is None else time.monotonic() - s.trial_start_t
        if s.trial_state != "running" and s.trial_end_elapsed is not None:
            elapsed = s.trial_end_elapsed
        # qpos order follows the model's body order: the ball's free joint, then the tool
        qpos = np.concatenate([[0.55, 0.05, 0.465, 1, 0, 0, 0], s.tool])
        return Snapshot(
            t_s=t,
            simulated=True,
            task=p.task,
            mode=p.mode,
            intent_adjusted=p.intent_adjusted,
            trial_state=s.trial_state,
            trial_number=s.trial_number,
            trial_elapsed_s=elapsed,
            attempts=s.attempts,
            failure_reason=s.failure_reason,
            gaze_px=s.gaze,
            gaze_valid=s.gaze is not None,
            fixating=True,
            p_intent=s.p_intent,
            confidence=s.ci,
            scaled_confidence=s.sci,
            guidance_gain=s.gain,
            target_world_m=tuple(float(x) for x in s.target),
            tool_world_m=tuple(float(x) for x in s.tool),
            stylus_world_m=tuple(float(x) for x in s.stylus),
            proxy_world_m=tuple(float(x) for x in s.proxy),
            # device frame: x right (= -world y), y up (= world z), z toward operator
            force_device_n=(-float(f[1]), float(f[2]), -float(f[0])),
            guidance_force_world_n=tuple(float(x) for x in f),
            boundary_set=dict(s.boundary_set),
            boundary_rendered=dict(s.rendered),
            approach_axis_world=(0.0, 0.0, 1.0),
            estop=s.estop,
            faults=("e-stop",) if s.estop else (),
            loops=(LoopStats("fake", self._rate_hz, self._rate_hz, period_ms, 0),),
            qpos=qpos,
            intent_model_synthetic=True,
            extra={
                "source": "fake",
                "operator": s.operator_kind,
                "T_world_camera": self._camera.T_world_camera.tolist(),
                "camera_size_px": list(CAMERA_SIZE_PX),
                "target_px": self._camera.project(s.target),
            },
        )


class _FakeState:
    def __init__(self) -> None:
        self.target = np.asarray(FakeRuntime.TARGETS_WORLD_M[0], dtype=float)
        self.target_idx = 0
        self.next_target_t = 5.0
        self.fixation_start_t = 0.0
        self.gaze: tuple[float, float] | None = None
        self.operator_gaze_px = (0.0, 0.0)
        self.operator_gaze_until = -1.0
        self.operator_kind = "simulated"
        self.operator_stylus_until = -1.0
        self.p_intent = 0.5
        self.ci = 0.0
        self.sci = -1.0
        self.gain = 0.0
        self.stylus = np.array([0.45, 0.0, 0.6])
        self.proxy = self.stylus.copy()
        self.tool = self.stylus.copy()
        self.force_world = np.zeros(3)
        self.boundary_set = {"bottom_radius_m": 0.03, "height_m": 0.0, "wall_angle_deg": 60.0}
        self.rendered = dict(self.boundary_set)
        self.estop = False
        self.trial_state = "idle"
        self.trial_number = 0
        self.trial_start_t: float | None = None
        self.trial_end_elapsed: float | None = None
        self.attempts = 0
        self.failure_reason: str | None = None
