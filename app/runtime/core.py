"""The core: one object that composes devices, controller and gaze pipeline per tick.

``Core.tick(now_s)`` is one haptic tick (1 kHz nominal). It is driven either by the
real-time process (:mod:`app.runtime.process`) with the wall clock, or by a headless
trial runner with a simulated clock as fast as the CPU allows. The core has no threads
and no clock of its own: ``now_s`` is the only time it knows, and the devices stamp
their samples on the same clock.

Per tick, in this order:

1. drain queued commands (the console only ever enqueues; state changes here, at a tick
   edge);
2. haptic task: read stylus -> assist step -> write force (zero in the safe state);
3. gaze task at the tracker's rate: the gaze path (fixation filter, target acquisition
   with its dwell / follow / retarget-distance rules, intent tracker); its target is
   moved by the task's offset along the approach axis or the view ray;
4. robot task at ``robot_rate_hz``: command the proxy position, step- and speed-limited;
   hold in the safe state;
5. the simulated world (``devices.extras["world"]``) steps one haptic period in
   lockstep; the trial monitor (``devices.extras["trial_monitor"]``) is updated;
6. the recorder sink gets its rows and may flush (it never blocks).

Safe state: e-stop (latched until :class:`~app.runtime.api.Rearm`), any exception in a
task or device (latched until Rearm), stylus data older than ``stylus_max_age_s`` (while
it lasts). In it the force is zero and the robot holds.
"""

from __future__ import annotations

import logging
import math
import time
from array import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from app.controller.boundary import BoundaryParams, closest_allowed_point
from app.devices.base import (
    DeviceDisconnected,
    DeviceSet,
    GazeSample,
    RobotCommand,
    RobotState,
    StylusSample,
)
from app.gaze.target import project_world_to_image
from app.runtime.api import (
    CountAttempt,
    EStop,
    LoopStats,
    MarkOutcome,
    OperatorInput,
    Rearm,
    ResetTrial,
    SetOperator,
    SetParams,
    Snapshot,
    StartTrial,
    StopTrial,
    TrialState,
    TunableParams,
)
from app.runtime.config import RuntimeConfig
from app.runtime.ports import ZERO3, AssistPort, AssistResult, GazePort, GazeResult, RecordSink

log = logging.getLogger("app.runtime.core")

NAN = float("nan")
NAN3 = (NAN, NAN, NAN)
MAX_QUEUED_COMMANDS = 1000

# Column order of the rows handed to the RecordSink (the recorder names them).
HAPTIC_COLUMNS = (
    "t_s",
    "stylus_x_device_m",
    "stylus_y_device_m",
    "stylus_z_device_m",
    "stylus_x_world_m",
    "stylus_y_world_m",
    "stylus_z_world_m",
    "proxy_x_world_m",
    "proxy_y_world_m",
    "proxy_z_world_m",
    "force_x_device_n",
    "force_y_device_n",
    "force_z_device_n",
    "bottom_radius_m",
    "height_m",
    "wall_angle_deg",
    "guidance_gain",
    "mode",
    "hold",
    "button_close",
)
GAZE_COLUMNS = (
    "t_s",
    "raw_x_px",
    "raw_y_px",
    "valid",
    "image_x_px",
    "image_y_px",
    "fixating",
    "fixation_x_px",
    "fixation_y_px",
    "g1",
    "g2",
    "g3",
    "p_intent",
    "confidence",
    "target_x_world_m",
    "target_y_world_m",
    "target_z_world_m",
)
ROBOT_COLUMNS = (
    "t_s",
    "cmd_x_world_m",
    "cmd_y_world_m",
    "cmd_z_world_m",
    "tool_x_world_m",
    "tool_y_world_m",
    "tool_z_world_m",
    "gripper_cmd_closed",
    "gripper_closed",
    "holding",
)


class World(Protocol):
    """The simulation stepped in lockstep with the haptic tick (``extras["world"]``)."""

    def step(self, dt_s: float) -> None: ...


class TrialMonitor(Protocol):
    """Failure/success detector of a trial (``extras["trial_monitor"]``).

    ``update(t_s)`` returns None while undecided, else ``(success, reason)``.
    """

    def update(self, t_s: float) -> tuple[bool, str | None] | None: ...


class OperatorInputSink(Protocol):
    """Who operates a simulated device set (``extras["operator_input"]``): the simulated
    eye and hand, or a person at a browser (mouse = gaze, steps = stylus).

    ``kind`` is ``"simulated"`` or ``"person"``; ``set_kind`` switches (SetOperator);
    ``apply`` takes one :class:`OperatorInput`. An older sink with only
    ``apply_operator_input(cmd)`` is still accepted (it cannot switch)."""

    kind: str

    def set_kind(self, kind: str) -> None: ...
    def apply(self, cmd: OperatorInput) -> None: ...


@dataclass
class TaskClock:
    """One loop's own clock, section timing and overrun counter."""

    name: str
    rate_hz: float
    window: int
    next_due_s: float = -math.inf
    last_start_s: float | None = None
    runs: int = 0
    overruns: int = 0
    last_section_us: float = 0.0
    max_section_us: float = 0.0
    _periods_s: array = field(default_factory=lambda: array("d"))
    _i: int = 0

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def due(self, now_s: float) -> bool:
        # 1 us slack: a clock built by summing 1 ms steps lands a hair before the edge.
        return now_s >= self.next_due_s - 1e-6

    def begin(self, now_s: float) -> None:
        if self.last_start_s is not None:
            p = now_s - self.last_start_s
            if len(self._periods_s) < self.window:
                self._periods_s.append(p)
            else:
                self._periods_s[self._i] = p
                self._i = (self._i + 1) % self.window
        self.last_start_s = now_s
        if self.next_due_s == -math.inf:
            self.next_due_s = now_s
        # Fell a whole period behind: count it and resync instead of bursting to catch up.
        if now_s - self.next_due_s >= self.period_s:
            self.overruns += 1
            self.next_due_s = now_s
        self.next_due_s += self.period_s

    def end(self, section_s: float) -> None:
        self.runs += 1
        us = section_s * 1e6
        self.last_section_us = us
        if us > self.max_section_us:
            self.max_section_us = us
        if section_s > self.period_s:
            self.overruns += 1

    def stats(self) -> LoopStats:
        ps = sorted(self._periods_s)
        if ps:
            p99 = ps[min(len(ps) - 1, int(0.99 * len(ps)))]
            mean = sum(ps) / len(ps)
            hz = 1.0 / mean if mean > 0 else 0.0
        else:
            p99, hz = 0.0, 0.0
        return LoopStats(
            name=self.name,
            rate_hz=self.rate_hz,
            measured_hz=hz,
            period_p99_ms=p99 * 1e3,
            overruns=self.overruns,
        )


def _limit_step(frm: tuple, to: tuple, max_step_m: float) -> tuple[float, float, float]:
    dx, dy, dz = to[0] - frm[0], to[1] - frm[1], to[2] - frm[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist <= max_step_m or dist == 0.0:
        return (float(to[0]), float(to[1]), float(to[2]))
    k = max_step_m / dist
    return (frm[0] + dx * k, frm[1] + dy * k, frm[2] + dz * k)


def _finite3(p: Any) -> bool:
    return p is not None and len(p) == 3 and all(math.isfinite(float(v)) for v in p)


def _rendered_hook(assist: Any) -> Callable[[tuple], None] | None:
    """Where to tell the controller what force was really rendered (device N).

    The port's ``note_rendered`` if it has one; else the wrapped controller's (the
    ``ControllerAssist`` adapter keeps it as ``_ctl`` and does not forward it yet); else
    None, with a warning: then the first force after the safe state is rate-limited from
    the controller's last computed force, not from the zero that was rendered."""
    fn = getattr(assist, "note_rendered", None)
    if not callable(fn):
        fn = getattr(getattr(assist, "_ctl", None), "note_rendered", None)
    if callable(fn):
        return fn
    log.warning(
        "assist port %s has no note_rendered: the force after a safe state is not "
        "ramped from zero by the controller",
        type(assist).__name__,
    )
    return None


def device_clock(devices: DeviceSet) -> Callable[[], float]:
    """The clock the devices stamp their samples on: ``extras["clock"]`` if given, else
    the simulated world's ``t_s`` (a simulation runs on its own time), else the host's
    monotonic clock (real devices)."""
    clock = devices.extras.get("clock")
    if clock is not None:
        return clock
    world = devices.extras.get("world")
    if world is not None and hasattr(world, "t_s"):
        return lambda: float(world.t_s)
    return time.monotonic


class Core:
    """Composes ``devices`` with the assist controller and the gaze pipeline.

    ``assist`` and ``gaze_pipeline`` default to the team's real modules, built from
    ``controller_config``/``gaze_config``/``intent_model`` by :mod:`app.runtime.adapters`;
    tests pass small fakes. ``recorder`` is optional (a :class:`RecordSink`).
    """

    def __init__(
        self,
        devices: DeviceSet,
        *,
        controller_config: Any = None,
        gaze_config: Any = None,
        runtime_config: RuntimeConfig | None = None,
        intent_model: Any = None,
        params: TunableParams | None = None,
        assist: AssistPort | None = None,
        gaze_pipeline: GazePort | None = None,
        recorder: RecordSink | None = None,
        intent_model_synthetic: bool = False,
    ) -> None:
        self._devices = devices
        self._cfg = runtime_config if runtime_config is not None else RuntimeConfig()
        self._params = params if params is not None else TunableParams()
        if assist is None or gaze_pipeline is None:
            from app.runtime import adapters

            if assist is None:
                assist = adapters.make_assist(
                    controller_config=controller_config,
                    params=self._params,
                    T_world_camera=devices.camera.T_world_camera,
                )
            if gaze_pipeline is None:
                gaze_pipeline = adapters.make_gaze_pipeline(
                    gaze_config=gaze_config,
                    intent_model=intent_model,
                    gaze=devices.gaze,
                    camera=devices.camera,
                )
        if not hasattr(assist, "assist_target"):
            # an older port without the task offset: use the gazed point as is
            assist.assist_target = lambda p, **_: (float(p[0]), float(p[1]), float(p[2]))
            log.warning("assist port %s has no assist_target: no target offset", type(assist))
        self._assist = assist
        self._note_rendered = _rendered_hook(assist)
        self._gaze_pipe = gaze_pipeline
        self._recorder = recorder
        self._intent_model_synthetic = intent_model_synthetic
        self._world = devices.extras.get("world")
        self._monitor = devices.extras.get("trial_monitor")
        self._operator = devices.extras.get("operator_input")
        self._assist.set_params(self._params)

        c = self._cfg
        w = c.stats_window
        gaze_rate = c.gaze_rate_hz or float(getattr(devices.gaze, "rate_hz", 0) or 60.0)
        self._haptic_clock = TaskClock("haptic", c.haptic_rate_hz, w)
        self._gaze_clock = TaskClock("gaze", gaze_rate, w)
        self._robot_clock = TaskClock("robot", c.robot_rate_hz, w)
        self._monitor_clock = TaskClock("monitor", c.robot_rate_hz, w)
        self._dt_s = 1.0 / c.haptic_rate_hz

        self._commands: deque = deque()  # append/popleft are atomic: safe from any thread
        self._now_s = 0.0
        self._start_s: float | None = None
        # safety
        self._estop = False
        self._latched: dict[str, str] = {}  # source -> message, cleared by Rearm
        self._stylus_stale = False
        self._was_holding = False
        # haptic
        self._stylus: StylusSample | None = None
        self._last_button = False
        self._result: AssistResult | None = None
        self._force: tuple[float, float, float] = ZERO3
        # gaze
        self._gaze_samples = 0  # processed so far (the publisher writes on a change)
        self._gaze_last_result: GazeResult | None = None
        self._gaze_last_valid_t_s: float | None = None
        self._gaze_stale = True
        self._target: tuple[float, float, float] | None = None
        self._no_depth_count = 0
        # robot
        self._robot_state: RobotState | None = None
        self._last_cmd: tuple[float, float, float] | None = None
        self._last_gripper = False
        self._last_boundary_update_s = -math.inf
        self.robot_boundary_updates = 0  # extra commands sent because the region moved
        self._last_cmd_t_s: float | None = None
        # trial
        self._trial_state: TrialState = "idle"
        self._trial_number = 0
        self._trial_t0_s = 0.0
        self._trial_t1_s: float | None = None
        self._attempts = 0
        self._failure_reason: str | None = None
        self._loops_cache: tuple[LoopStats, ...] | None = None
        self._loops_cache_t_s = 0.0
        self._warned: dict[str, str] = {}  # key -> message, shown in the snapshot

    # ---- public -----------------------------------------------------------------------

    def submit(self, command: Any) -> None:
        """Queue a command; it is applied at the start of the next tick. Thread-safe."""
        if len(self._commands) >= MAX_QUEUED_COMMANDS and not isinstance(command, EStop):
            raise RuntimeError(f"command queue full ({MAX_QUEUED_COMMANDS}); core not ticking?")
        self._commands.append(command)

    def params(self) -> TunableParams:
        return self._params

    @property
    def holding(self) -> bool:
        """True in the safe state: zero force, robot holds."""
        return self._estop or bool(self._latched) or self._stylus_stale

    @property
    def gaze_samples_processed(self) -> int:
        """How many gaze samples the gaze task has processed (a new one -> publish)."""
        return self._gaze_samples

    @property
    def operator_kind(self) -> str:
        """``"simulated"`` or ``"person"``: the operator sink's kind; without one, a
        simulated set is operated by its simulation (or a test), real devices by a
        person."""
        k = getattr(self._operator, "kind", None)
        if k in ("simulated", "person"):
            return k
        return "simulated" if self._devices.simulated else "person"

    @property
    def config(self) -> RuntimeConfig:
        return self._cfg

    @property
    def devices(self) -> DeviceSet:
        return self._devices

    def safe_stop(self) -> None:
        """Zero force and hold the robot now (shutdown, or the driver itself failed)."""
        self._write_zero_force()
        try:
            self._devices.robot.hold()
        except Exception as exc:  # noqa: BLE001
            log.error("robot hold failed: %r", exc)

    def loop_stats(self, *, max_age_s: float = 0.5) -> tuple[LoopStats, ...]:
        """Per-loop stats, recomputed at most every ``max_age_s`` of core time (the p99
        sorts the whole window, too slow to do on every snapshot)."""
        if self._loops_cache is None or self._now_s - self._loops_cache_t_s >= max_age_s:
            clocks = (self._haptic_clock, self._gaze_clock, self._robot_clock)
            if self._monitor is not None:
                clocks += (self._monitor_clock,)
            self._loops_cache = tuple(c.stats() for c in clocks)
            self._loops_cache_t_s = self._now_s
        return self._loops_cache

    def faults(self) -> tuple[str, ...]:
        out = []
        if self._estop:
            out.append("e-stop latched (re-arm to continue)")
        out.extend(self._latched.values())
        if self._stylus_stale:
            out.append(
                f"stylus data older than {self._cfg.stylus_max_age_s * 1e3:.0f} ms: zero force, "
                "robot holds"
            )
        return tuple(out)

    def tick(self, now_s: float) -> None:
        """One haptic tick at time ``now_s`` (seconds, the devices' clock)."""
        self._now_s = now_s
        if self._start_s is None:
            self._start_s = now_s
        self._drain_commands(now_s)
        self._run(self._haptic_clock, "haptic", self._haptic_step, now_s)
        if self._gaze_clock.due(now_s):
            self._run(self._gaze_clock, "gaze", self._gaze_step, now_s)
        if self._robot_clock.due(now_s):
            self._run(self._robot_clock, "robot", self._robot_step, now_s)
        if self._world is not None:
            try:
                self._world.step(self._dt_s)
            except Exception as exc:  # noqa: BLE001 - any fault -> safe state
                self._fault("world", exc)
        if self._monitor is not None and self._monitor_clock.due(now_s):
            self._run(self._monitor_clock, "monitor", self._monitor_step, now_s)
        self._update_safe_state(now_s)
        if self._recorder is not None:
            try:
                self._recorder.poll(now_s)
            except Exception as exc:  # noqa: BLE001
                self._warn_once("recorder", f"recorder failed: {exc!r}")

    def snapshot(self) -> Snapshot:
        """The latest state, immutable. Cheap enough for the publisher (~100-200 Hz),
        not for every tick."""
        r = self._result
        g = self._gaze_last_result
        p = self._params
        has_target = self._target is not None
        confidence = 0.0 if (self._gaze_stale or not has_target or g is None) else g.confidence
        if self._trial_state == "running":
            elapsed = self._now_s - self._trial_t0_s
        elif self._trial_t1_s is not None:
            elapsed = self._trial_t1_s - self._trial_t0_s
        else:
            elapsed = 0.0
        tool = self._robot_state.tool_pos_world_m if self._robot_state is not None else NAN3
        bset = r.boundary_set if r is not None else (p.bottom_radius_m, p.height_m, 0.0)
        brend = r.boundary_rendered if r is not None else bset

        def _bd(b: tuple) -> dict[str, float]:
            return {"bottom_radius_m": b[0], "height_m": b[1], "wall_angle_deg": b[2]}

        warnings = []
        if self._gaze_stale:
            warnings.append(
                f"no valid gaze for more than {self._cfg.gaze_max_age_s} s: confidence 0"
            )
        warnings.extend(self._warned.values())
        extra = {
            "warnings": tuple(warnings),
            "holding": self.holding,
            "no_depth_count": self._no_depth_count,
            "operator": self.operator_kind,
            "gaze_samples": self._gaze_samples,
            "section_us": {
                c.name: c.last_section_us
                for c in (self._haptic_clock, self._gaze_clock, self._robot_clock)
            },
            "section_max_us": {
                c.name: c.max_section_us
                for c in (self._haptic_clock, self._gaze_clock, self._robot_clock)
            },
        }
        seed = getattr(self._world, "seed", None)
        if isinstance(seed, int | np.integer):
            extra["scene_seed"] = int(seed)  # the console rebuilds its scene on a change
        return Snapshot(
            t_s=self._now_s,
            simulated=bool(self._devices.simulated),
            task=p.task,
            mode=p.mode,
            intent_adjusted=p.intent_adjusted,
            trial_state=self._trial_state,
            trial_number=self._trial_number,
            trial_elapsed_s=elapsed,
            attempts=self._attempts,
            failure_reason=self._failure_reason,
            gaze_px=(g.image_px if (g is not None and not self._gaze_stale) else None),
            gaze_valid=not self._gaze_stale and g is not None and g.image_px is not None,
            fixating=bool(g.fixating) if g is not None and not self._gaze_stale else False,
            p_intent=0.0 if (g is None or self._gaze_stale) else g.p_intent,
            confidence=confidence,
            scaled_confidence=r.scaled_confidence if r is not None else -1.0,
            guidance_gain=(r.guidance_gain if r is not None and not self.holding else 0.0),
            target_world_m=self._target,
            tool_world_m=tuple(tool),
            stylus_world_m=r.stylus_world_m if r is not None else NAN3,
            proxy_world_m=r.proxy_world_m if r is not None else NAN3,
            force_device_n=self._force,
            guidance_force_world_n=(
                r.guidance_force_world_n if r is not None and not self.holding else ZERO3
            ),
            boundary_set=_bd(bset),
            boundary_rendered=_bd(brend),
            approach_axis_world=r.approach_axis_world if r is not None else (0.0, 0.0, 1.0),
            estop=self._estop,
            faults=self.faults(),
            loops=self.loop_stats(),
            qpos=self._qpos(),
            intent_model_synthetic=self._intent_model_synthetic,
            extra=extra,
        )

    # ---- tasks ------------------------------------------------------------------------

    def _run(self, clock: TaskClock, name: str, fn, now_s: float) -> None:
        clock.begin(now_s)
        t0 = time.perf_counter()
        try:
            fn(now_s)
        except Exception as exc:  # noqa: BLE001 - any fault -> safe state, shown and logged
            self._fault(name, exc)
        clock.end(time.perf_counter() - t0)

    def _haptic_step(self, now_s: float) -> None:
        dev = self._devices.haptic
        try:
            s = dev.read()
        except DeviceDisconnected as exc:
            self._fault("haptic", exc)  # writes the zero force
            return
        if not (_finite3(s.pos_device_m) and _finite3(s.vel_device_m_s)):
            # A device fault (latched until Rearm), not data the controller may step on.
            raise ValueError(
                f"stylus sample not finite: pos_device_m={s.pos_device_m!r}, "
                f"vel_device_m_s={s.vel_device_m_s!r}"
            )
        self._stylus = s
        # Written so that a NaN timestamp counts as stale (NaN compares False).
        self._stylus_stale = not ((now_s - s.t_s) <= self._cfg.stylus_max_age_s)
        if s.button_close and not self._last_button and self._trial_state == "running":
            self._attempts += 1
            self._event(now_s, "attempt", "operator", f"close button, attempt {self._attempts}")
        self._last_button = s.button_close
        holding = self.holding
        if holding:
            # Zero first: the controller below may still fault, the hand must not feel it.
            self._write_zero_force()
        r = self._assist.step(
            t_s=now_s,
            dt_s=self._dt_s,
            stylus=s,
            target_world_m=self._target,
            confidence=self._confidence(),
        )
        self._result = r
        if holding:
            # The step above ran (it keeps the proxy and ramps alive) but zero was
            # rendered: its force-change limit must start from zero at the re-arm.
            self._notify_rendered(ZERO3)
        else:
            f = r.force_device_n
            if not _finite3(f):
                raise ValueError(f"controller produced a non-finite force {f!r}")
            self._force = (float(f[0]), float(f[1]), float(f[2]))
            dev.write_force(self._force)
            self._keep_held_command_allowed(now_s)
        if self._recorder is not None:
            p, sw, px, f, b = (
                s.pos_device_m,
                r.stylus_world_m,
                r.proxy_world_m,
                self._force,
                (r.boundary_rendered),
            )
            self._recorder.haptic(
                (
                    now_s,
                    p[0],
                    p[1],
                    p[2],
                    sw[0],
                    sw[1],
                    sw[2],
                    px[0],
                    px[1],
                    px[2],
                    f[0],
                    f[1],
                    f[2],
                    b[0],
                    b[1],
                    b[2],
                    0.0 if holding else r.guidance_gain,
                    self._params.mode,
                    holding,
                    s.button_close,
                )
            )

    def _confidence(self) -> float:
        g = self._gaze_last_result
        if g is None or self._gaze_stale:
            return 0.0
        return g.confidence

    def _gaze_step(self, now_s: float) -> None:
        dev = self._devices.gaze
        samples = dev.read_new()
        for s in samples:
            self._push_gaze(s)
        last = self._gaze_last_valid_t_s
        ref = last if last is not None else self._start_s
        self._gaze_stale = (now_s - ref) > self._cfg.gaze_max_age_s or last is None

    def _push_gaze(self, s: GazeSample) -> None:
        r = self._gaze_pipe.push(
            s, camera=self._devices.camera, end_effector_px=self._end_effector_px()
        )
        self._gaze_samples += 1
        self._gaze_last_result = r
        if s.valid:
            self._gaze_last_valid_t_s = s.t_s
        # The gaze path owns the target rules (dwell, follow, retarget distance); the
        # core moves the assist target when that path's target changes.
        if r.target_changed and r.target_world_m is not None and _finite3(r.target_world_m):
            self._set_target(tuple(float(x) for x in r.target_world_m), s.t_s)
        if r.target_missed:
            # SPEC 4: no valid depth under a fixation -> no new target (counted).
            self._no_depth_count += 1
        if self._recorder is not None:
            ip = r.image_px or (NAN, NAN)
            fp = r.fixation_image_px or (NAN, NAN)
            ft = r.features or NAN3
            t = self._target or NAN3
            self._recorder.gaze(
                (
                    s.t_s,
                    s.x_px,
                    s.y_px,
                    s.valid,
                    ip[0],
                    ip[1],
                    r.fixating,
                    fp[0],
                    fp[1],
                    ft[0],
                    ft[1],
                    ft[2],
                    r.p_intent,
                    r.confidence,
                    t[0],
                    t[1],
                    t[2],
                )
            )

    def _set_target(self, surface_world_m: tuple, t_s: float) -> None:
        # The gaze lands on the surface; the tool works deeper by the task's offset, along
        # the approach axis or the view ray from the camera (the controller config owns it).
        p = self._assist.assist_target(surface_world_m, camera_world_m=self._camera_world_m())
        new = (float(p[0]), float(p[1]), float(p[2]))
        if new != self._target:
            self._target = new
            self._event(
                t_s, "target", "gaze", "target_world_m=({:.4f}, {:.4f}, {:.4f})".format(*new)
            )

    def _camera_world_m(self) -> tuple[float, float, float] | None:
        """The camera's position (world m, translation of T_world_camera); None if unknown."""
        try:
            T = np.asarray(self._devices.camera.T_world_camera, dtype=float)
            p = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
        except Exception:  # noqa: BLE001 - optional: the offset falls back to the axis
            return None
        return p if all(math.isfinite(v) for v in p) else None

    def _end_effector_px(self) -> tuple[float, float] | None:
        """The tool point projected into the camera image (px), for the targeter's
        end-effector filter; None if unknown or behind the camera."""
        st = self._robot_state
        cam = self._devices.camera
        if st is None:
            return None
        try:
            return project_world_to_image(st.tool_pos_world_m, cam.intrinsics, cam.T_world_camera)
        except Exception:  # noqa: BLE001 - an optional filter input, not a fault
            return None

    def _robot_step(self, now_s: float) -> None:
        robot = self._devices.robot
        st = robot.read_state()
        self._robot_state = st
        if not _finite3(st.tool_pos_world_m):
            # The limiter starts from the measured tool: a NaN there would become a NaN
            # command. Hold now (the fault latches; the safe state holds it from then on).
            robot.hold()
            raise ValueError(f"measured tool position not finite {st.tool_pos_world_m!r}")
        if self.holding or self._result is None:
            robot.hold()
            # Restart the limiter from where the arm is, so a re-arm never jumps.
            self._last_cmd = tuple(st.tool_pos_world_m)
            self._last_cmd_t_s = now_s
            cmd_pos, gripper = self._last_cmd, st.gripper_closed
        else:
            if self._last_cmd is None:
                self._last_cmd = tuple(st.tool_pos_world_m)
                self._last_cmd_t_s = now_s
            desired = self._result.robot_target_world_m
            if not _finite3(desired):
                raise ValueError(f"controller produced a non-finite robot target {desired!r}")
            dt = now_s - (self._last_cmd_t_s if self._last_cmd_t_s is not None else now_s)
            dt = min(max(dt, 0.0), 2.0 / self._cfg.robot_rate_hz)
            max_step = min(self._cfg.robot_max_step_m, self._cfg.robot_max_speed_m_s * dt)
            # The straight step toward an allowed target may cut through the forbidden
            # region (the allowed region is not convex): move it back onto the region.
            cmd_pos = self._allowed_command(_limit_step(self._last_cmd, desired, max_step))
            if not _finite3(cmd_pos):  # never command NaN, whatever produced it
                robot.hold()
                raise ValueError(f"robot command not finite {cmd_pos!r}")
            gripper = bool(self._stylus.button_close) if self._stylus is not None else False
            robot.command(RobotCommand(tool_pos_world_m=cmd_pos, gripper_closed=gripper))
            self._last_cmd, self._last_cmd_t_s = cmd_pos, now_s
            self._last_gripper = gripper
        if self._recorder is not None:
            tp = st.tool_pos_world_m
            self._recorder.robot(
                (
                    now_s,
                    cmd_pos[0],
                    cmd_pos[1],
                    cmd_pos[2],
                    tp[0],
                    tp[1],
                    tp[2],
                    gripper,
                    st.gripper_closed,
                    self.holding,
                )
            )

    def _allowed_command(self, p: tuple) -> tuple:
        """``p`` (world, m) moved onto the region the rendered boundary allows; ``p``
        itself when it is allowed or when no boundary is rendered."""
        r = self._result
        if r is None or self._params.mode != "boundary" or r.target_rendered_world_m is None:
            return p
        s_m, h_m, theta_deg = r.boundary_rendered
        if h_m <= 0.0:
            return p
        params = BoundaryParams(bottom_radius_m=s_m, height_m=h_m, wall_angle_deg=theta_deg)
        q = closest_allowed_point(p, r.target_rendered_world_m, params, r.approach_axis_world)
        return p if q == tuple(p) else q

    def _keep_held_command_allowed(self, now_s: float) -> None:
        """The robot holds its last command for a whole robot period (50 ms at 20 Hz)
        while the rendered boundary may keep tightening (rising confidence: S shrinks,
        H and theta grow). When it moves onto the held command, send the nearest allowed
        point at once (at most every ``robot_boundary_update_min_s``), so the robot is
        never commanded into the forbidden region; the region moves at bounded speed, so
        this command moves continuously too."""
        held = self._last_cmd
        if (
            held is None
            or now_s - self._last_boundary_update_s < self._cfg.robot_boundary_update_min_s
        ):
            return
        safe = self._allowed_command(held)
        if safe is held:
            return
        self._last_boundary_update_s = now_s
        self._devices.robot.command(
            RobotCommand(tool_pos_world_m=safe, gripper_closed=self._last_gripper)
        )
        self._last_cmd = safe
        self.robot_boundary_updates += 1

    def _monitor_step(self, now_s: float) -> None:
        if self._trial_state != "running":
            return
        verdict = self._monitor.update(now_s)
        if verdict is None:
            return
        success, reason = verdict
        self._close_trial(now_s, "succeeded" if success else "failed", reason, who="monitor")

    # ---- safety -----------------------------------------------------------------------

    def _fault(self, source: str, exc: BaseException) -> None:
        msg = f"{source}: {type(exc).__name__}: {exc}"
        if source not in self._latched:
            # Once per source while latched: a message that changes every tick (a time,
            # a value) must not log and record at 1 kHz. The shown text stays current.
            log.error("fault in %s -> safe state (zero force, robot holds): %s", source, msg)
            self._event(self._now_s, "fault", source, msg)
        self._latched[source] = msg
        self._write_zero_force()

    def _notify_rendered(self, force_device_n: tuple) -> None:
        fn = self._note_rendered
        if fn is not None:
            try:
                fn(force_device_n)
            except Exception as exc:  # noqa: BLE001 - a hint to the controller, never a fault
                self._warn_once("note_rendered", f"assist note_rendered failed: {exc!r}")

    def _write_zero_force(self) -> None:
        self._force = ZERO3
        self._notify_rendered(ZERO3)
        try:
            self._devices.haptic.write_force(ZERO3)
        except Exception as exc:  # noqa: BLE001
            if "haptic-write" not in self._latched:
                log.error("cannot write zero force: %r", exc)
            self._latched["haptic-write"] = f"haptic: cannot write force: {exc!r}"

    def _update_safe_state(self, now_s: float) -> None:
        holding = self.holding
        if holding and not self._was_holding:
            # Enter the safe state now, not at the next robot period.
            self._write_zero_force()
            try:
                self._devices.robot.hold()
            except Exception as exc:  # noqa: BLE001
                self._latched["robot-hold"] = f"robot: hold failed: {exc!r}"
                log.error("robot hold failed: %r", exc)
            self._event(now_s, "safe_state", "core", "; ".join(self.faults()))
        elif self._was_holding and not holding:
            self._event(now_s, "resume", "core", "safe state cleared")
        self._was_holding = holding

    # ---- commands ---------------------------------------------------------------------

    def _drain_commands(self, now_s: float) -> None:
        q = self._commands
        while q:
            cmd = q.popleft()
            try:
                self._apply(cmd, now_s)
            except Exception as exc:  # noqa: BLE001 - a bad command must not stop the loop
                self._warn_once(f"cmd:{type(cmd).__name__}", f"command {cmd!r} failed: {exc!r}")
                log.warning("command %r failed: %r", cmd, exc)

    def _apply(self, cmd: Any, now_s: float) -> None:
        if isinstance(cmd, EStop):
            if not self._estop:
                log.warning("e-stop by %s", cmd.who)
            self._estop = True
            self._write_zero_force()
            self._event(now_s, "estop", cmd.who, "")
        elif isinstance(cmd, Rearm):
            self._estop = False
            self._latched.clear()
            self._last_cmd = None
            self._event(now_s, "rearm", cmd.who, "")
        elif isinstance(cmd, SetParams):
            new = cmd.update.apply_to(self._params)
            changes = cmd.update.model_dump(exclude_none=True)
            self._assist.set_params(new)
            self._params = new
            self._event(now_s, "params", cmd.who, repr(changes))
        elif isinstance(cmd, StartTrial):
            if self._trial_state == "running":
                self._close_trial(now_s, "stopped", "restarted", who=cmd.who)
            if cmd.seed is not None and hasattr(self._world, "reset"):
                # a new scene: the world rebuilds itself (and its trial monitor)
                self._reset_pipeline()
                self._world.reset(seed=cmd.seed)
            elif self._monitor is not None and hasattr(self._monitor, "reset"):
                # same world, new trial: judged afresh (a decided monitor would end it)
                self._monitor.reset(now_s)
            self._trial_number += 1
            self._trial_state = "running"
            self._trial_t0_s, self._trial_t1_s = now_s, None
            self._attempts, self._failure_reason = 0, None
            if self._recorder is not None:
                self._recorder.trial_started(
                    now_s,
                    self._trial_number,
                    {
                        "who": cmd.who,
                        "seed": cmd.seed,
                        "simulated": bool(self._devices.simulated),
                        "params": self._params.model_dump(),
                    },
                )
            self._event(now_s, "trial_start", cmd.who, f"trial {self._trial_number}")
        elif isinstance(cmd, StopTrial):
            if self._trial_state == "running":
                self._close_trial(now_s, "stopped", None, who=cmd.who)
        elif isinstance(cmd, MarkOutcome):
            state: TrialState = "succeeded" if cmd.success else "failed"
            if self._trial_state == "running":
                self._close_trial(now_s, state, cmd.reason, who=cmd.who)
            elif self._trial_number > 0:
                self._trial_state, self._failure_reason = state, cmd.reason
                self._event(now_s, "outcome", cmd.who, f"{state} {cmd.reason or ''}".strip())
        elif isinstance(cmd, CountAttempt):
            self._attempts += 1
            self._event(now_s, "attempt", cmd.who, f"attempt {self._attempts}")
        elif isinstance(cmd, ResetTrial):
            if self._trial_state == "running":
                self._close_trial(now_s, "stopped", "reset", who=cmd.who)
            self._reset_pipeline()
            if hasattr(self._world, "reset"):
                self._world.reset(seed=None)
            self._trial_state, self._failure_reason, self._attempts = "idle", None, 0
            self._trial_t1_s = None
            self._event(now_s, "reset", cmd.who, "")
        elif isinstance(cmd, OperatorInput):
            op = self._operator
            if op is None:
                self._warn_once("operator", "these devices take no browser operator input")
            elif hasattr(op, "apply"):
                op.apply(cmd)
            else:
                op.apply_operator_input(cmd)
        elif isinstance(cmd, SetOperator):
            op = self._operator
            if op is None or not hasattr(op, "set_kind"):
                self._warn_once(
                    "operator-kind", f"these devices cannot switch the operator to {cmd.kind!r}"
                )
            else:
                before = self.operator_kind
                op.set_kind(cmd.kind)
                if self.operator_kind != before:
                    self._event(now_s, "operator", cmd.who, f"{before} -> {self.operator_kind}")
        else:
            raise TypeError(f"unknown command type {type(cmd).__name__}")

    def _reset_pipeline(self) -> None:
        self._gaze_pipe.reset()
        self._assist.reset()
        self._target = None
        self._gaze_last_result = None
        self._last_cmd = None

    def _close_trial(self, now_s: float, state: TrialState, reason: str | None, *, who: str):
        self._trial_state, self._failure_reason = state, reason
        self._trial_t1_s = now_s
        self._event(now_s, "trial_end", who, f"{state} {reason or ''}".strip())
        if self._recorder is not None:
            self._recorder.trial_closed(now_s, self._trial_number, state)

    # ---- misc -------------------------------------------------------------------------

    def _event(self, t_s: float, kind: str, who: str, detail: str) -> None:
        if self._recorder is not None:
            try:
                self._recorder.event(t_s, kind, who, detail)
            except Exception as exc:  # noqa: BLE001
                self._warn_once("recorder", f"recorder failed: {exc!r}")

    def _warn_once(self, key: str, msg: str) -> None:
        if self._warned.get(key) != msg:
            log.warning(msg)
            self._warned[key] = msg

    def _qpos(self) -> np.ndarray | None:
        w = self._world
        if w is None:
            return None
        q = getattr(w, "qpos", None)
        if callable(q):
            q = q()
        if q is None and getattr(w, "data", None) is not None:  # a MuJoCo world
            q = getattr(w.data, "qpos", None)
        return None if q is None else np.array(q, dtype=float, copy=True)
