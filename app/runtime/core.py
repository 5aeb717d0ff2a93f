"""The core: one object that composes devices, controller and gaze pipeline per tick.

``Core.tick(now_s)`` is one haptic tick (1 kHz nominal). It is driven either by the
real-time process (:mod:`app.runtime.process`) with the wall clock, or by a headless
trial runner with a simulated clock as fast as the CPU allows. The core has no threads
and no clock of its own: ``now_s`` is the only time it knows, and the devices stamp
their samples on the same clock.

Per tick, in this order:

1. drain queued commands (the console only ever enqueues; state changes here, at a tick
   edge; what each command does is :mod:`app.runtime.core_commands`);
2. haptic task: read stylus -> assist step -> write force (zero in the safe state);
3. gaze task at the tracker's rate: the gaze path (fixation filter, target acquisition
   with its dwell / follow / retarget-distance rules, intent tracker); its target is
   moved by the task's offset along the approach axis or the view ray;
4. robot task at ``robot_rate_hz``: command the proxy position, step- and speed-limited;
   hold in the safe state;
5. the simulated world (``devices.sim.world``) steps one haptic period in lockstep; the
   trial monitor (``devices.sim.trial_monitor``) is updated;
6. the recorder sink gets its rows and may flush (it never blocks).

Safe state: e-stop (latched until :class:`~app.runtime.api.Rearm`), any exception in a
task or device (latched until Rearm), stylus data older than ``stylus_max_age_s`` (while
it lasts). In it the force is zero and the robot holds.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

from app.devices.base import DeviceDisconnected, DeviceSet, StylusSample
from app.runtime.api import LoopStats, Snapshot, TunableParams
from app.runtime.clock import TaskClock, section_times
from app.runtime.columns import haptic_row
from app.runtime.config import RuntimeConfig
from app.runtime.core_commands import CoreCommands
from app.runtime.gaze_task import GazeTask
from app.runtime.intent_slot import IntentModelSlot
from app.runtime.params import ParamSchema, default_schema
from app.runtime.ports import ZERO3, AssistPort, AssistResult, GazePort, RecordSink
from app.runtime.robot_task import RobotTask, finite3
from app.runtime.safety import SafeState
from app.runtime.sim_link import SimLink
from app.runtime.trial_book import TrialBook

log = logging.getLogger("app.runtime.core")

NAN = float("nan")
NAN3 = (NAN, NAN, NAN)
SCENE_RECORD_PERIOD_S = 1.0 / 30.0  # simulation joint state in the recording (for replay)


class Core:
    """Composes ``devices`` with the assist controller and the gaze pipeline.

    ``assist`` and ``gaze_pipeline`` default to the team's real modules, built from
    ``controller_config``/``gaze_config``/``intent_model`` by :mod:`app.runtime.adapters`;
    tests pass small fakes. ``recorder`` is optional (a :class:`RecordSink`).
    ``param_schema`` checks every parameter update (default: from ``controller_config``,
    else the embedded controller defaults). The system builds all of these from one
    config (:mod:`app.system.build`).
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
        param_schema: ParamSchema | None = None,
        first_trial_number: int = 1,
    ) -> None:
        """``first_trial_number``: the number the first trial gets (a recorded study's
        numbers continue across runs)."""
        self._devices = devices
        self._cfg = runtime_config if runtime_config is not None else RuntimeConfig()
        if param_schema is None:
            param_schema = (
                default_schema()
                if controller_config is None
                else ParamSchema.from_controller_config(controller_config)
            )
        self._schema = param_schema
        params = params if params is not None else param_schema.initial(self._cfg.task)
        if assist is None or gaze_pipeline is None:
            from app.runtime import adapters

            if assist is None:
                assist = adapters.make_assist(
                    controller_config=controller_config,
                    params=params,
                    T_world_camera=devices.camera.T_world_camera,
                )
            if gaze_pipeline is None:
                gaze_pipeline = adapters.make_gaze_pipeline(
                    gaze_config=gaze_config,
                    intent_settings=None if controller_config is None else controller_config.intent,
                    intent_model=intent_model,
                    gaze=devices.gaze,
                    camera=devices.camera,
                )
        self._assist = assist
        self._gaze_pipe = gaze_pipeline
        self._recorder = recorder
        self._intent = IntentModelSlot(gaze_pipeline, synthetic=intent_model_synthetic)
        self._next_scene_record_s = -math.inf
        self._sim = SimLink(devices, event=self._event, warn_once=self._warn_once)
        self._world = self._sim.world
        self._monitor = self._sim.monitor
        self._assist.set_params(params)

        c = self._cfg
        w = c.stats_window
        gaze_rate = c.gaze_rate_hz or float(getattr(devices.gaze, "rate_hz", 0) or 60.0)
        self._haptic_clock = TaskClock("haptic", c.haptic_rate_hz, w)
        self._gaze_clock = TaskClock("gaze", gaze_rate, w)
        self._robot_clock = TaskClock("robot", c.robot_rate_hz, w)
        self._monitor_clock = TaskClock("monitor", c.robot_rate_hz, w)
        self._dt_s = 1.0 / c.haptic_rate_hz

        self._now_s = 0.0
        self._warned: dict[str, str] = {}  # key -> message, shown in the snapshot
        self._safety = SafeState(
            devices,
            stylus_max_age_s=c.stylus_max_age_s,
            note_rendered=assist.note_rendered,
            event=self._event,
            warn_once=self._warn_once,
        )
        # haptic
        self._stylus: StylusSample | None = None
        self._last_button = False
        self._result: AssistResult | None = None
        self._gaze = GazeTask(
            gaze_pipeline,
            devices,
            assist,
            recorder=recorder,
            event=self._event,
        )
        self._robot = RobotTask(devices.robot, c, recorder)
        self._trial = TrialBook(recorder, self._event, first_number=first_trial_number)
        self._commands = CoreCommands(
            devices=devices,
            schema=param_schema,
            params=params,
            assist=assist,
            safety=self._safety,
            robot=self._robot,
            trial=self._trial,
            sim=self._sim,
            gaze=self._gaze,
            intent=self._intent,
            event=self._event,
            warn_once=self._warn_once,
        )
        self._loops_cache: tuple[LoopStats, ...] | None = None
        self._loops_cache_t_s = 0.0

    # ---- public -----------------------------------------------------------------------

    def continue_trial_numbers_after(self, number: int) -> None:
        """The next trial's number is above ``number`` (see TrialBook.continue_after)."""
        self._trial.continue_after(number)

    def submit(self, command: Any) -> None:
        """Queue a command; it is applied at the start of the next tick. Thread-safe."""
        self._commands.submit(command)

    def estop_now(self, who: str) -> None:
        """Zero force and the e-stop latched at once, between ticks, ahead of every
        queued command (the core process's e-stop line). The :class:`EStop` command
        itself follows through the queue and does the rest (trial paused or aborted,
        the event with who sent it)."""
        self._safety.engage_estop(self._now_s, who, event=False)

    def params(self) -> TunableParams:
        return self._commands.params

    @property
    def param_schema(self) -> ParamSchema:
        """Ranges and presets every parameter update is checked against."""
        return self._schema

    @property
    def holding(self) -> bool:
        """True in the safe state: zero force, robot holds."""
        return self._safety.holding

    @property
    def gaze_samples_processed(self) -> int:
        """How many gaze samples the gaze task has processed (a new one -> publish)."""
        return self._gaze.samples_processed

    @property
    def operator_kind(self) -> str:
        """``"simulated"`` or ``"person"``: who operates (see :class:`SimLink`)."""
        return self._sim.operator_kind

    @property
    def config(self) -> RuntimeConfig:
        return self._cfg

    @property
    def devices(self) -> DeviceSet:
        return self._devices

    @property
    def gaze_pipeline(self) -> GazePort:
        """The gaze port the gaze task pushes samples through."""
        return self._gaze_pipe

    @property
    def task_clocks(self) -> tuple[TaskClock, ...]:
        """The loops' clocks (haptic, gaze, robot, monitor): rates and stats windows."""
        return (self._haptic_clock, self._gaze_clock, self._robot_clock, self._monitor_clock)

    @property
    def limits(self) -> dict[str, float]:
        """The safety and robot-command limits the tasks apply (s, world m, m/s)."""
        return {"stylus_max_age_s": self._safety.stylus_max_age_s, **self._robot.limits}

    @property
    def assist(self) -> AssistPort:
        """The assist port the haptic task steps."""
        return self._assist

    @property
    def target_world_m(self) -> tuple[float, float, float] | None:
        """The current assist target (world m, task offset applied), or None."""
        return self._gaze.target_world_m

    @property
    def last_assist_result(self) -> AssistResult | None:
        """The latest haptic tick's assist result (None before the first tick)."""
        return self._result

    @property
    def recorder(self) -> RecordSink | None:
        """The sink the core records into (the process drains it at shutdown)."""
        return self._recorder

    def safe_stop(self) -> None:
        """Zero force and hold the robot now (shutdown, or the driver itself failed)."""
        self._safety.write_zero_force()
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
        return self._safety.faults()

    def tick(self, now_s: float) -> None:
        """One haptic tick at time ``now_s`` (seconds, the devices' clock)."""
        self._now_s = now_s
        self._commands.drain(now_s)
        self._run(self._haptic_clock, "haptic", self._haptic_step, now_s)
        if self._gaze_clock.due(now_s):
            self._run(self._gaze_clock, "gaze", self._gaze_step, now_s)
        if self._robot_clock.due(now_s):
            self._run(self._robot_clock, "robot", self._robot_step, now_s)
        if self._world is not None:
            try:
                self._world.step(self._dt_s)
            except Exception as exc:  # noqa: BLE001 - any fault -> safe state
                self._safety.fault("world", exc, now_s)
        if self._monitor is not None and self._monitor_clock.due(now_s):
            self._run(self._monitor_clock, "monitor", self._monitor_step, now_s)
        safety = self._safety
        safety.update(now_s)
        if safety.any_latched and self._trial.open:
            # a fault ends the trial: recorded as aborted with the reason, not a failure
            self._trial.abort(now_s, "fault: " + "; ".join(safety.latched_faults), who="core")
        if self._recorder is not None:
            try:
                if self._world is not None and now_s >= self._next_scene_record_s:
                    # the scene state a replay needs (arm, ball, strip), at the console's rate
                    self._next_scene_record_s = now_s + SCENE_RECORD_PERIOD_S
                    q = self._sim.qpos()
                    if q is not None:
                        self._recorder.scene((now_s, q.tolist()))
                self._recorder.poll(now_s)
            except Exception as exc:  # noqa: BLE001
                self._warn_once("recorder", f"recorder failed: {exc!r}")

    def snapshot(self) -> Snapshot:
        """The latest state, immutable. Cheap enough for the publisher (~100-200 Hz),
        not for every tick."""
        r = self._result
        gaze = self._gaze
        p = self._commands.params
        trial = self._trial
        robot_state = self._robot.state
        tool = robot_state.tool_pos_world_m if robot_state is not None else NAN3
        bset = r.boundary_set if r is not None else (p.bottom_radius_m, p.height_m, 0.0)
        brend = r.boundary_rendered if r is not None else bset

        def _bd(b: tuple) -> dict[str, float]:
            return {"bottom_radius_m": b[0], "height_m": b[1], "wall_angle_deg": b[2]}

        warnings = []
        if gaze.stale:
            warnings.append(f"no valid gaze for more than {gaze.tracking_loss_s} s: confidence 0")
        if not getattr(self._devices.haptic, "force_feedback", True):
            warnings.append(
                "the haptic device has no force feedback (position only): "
                "guidance and the boundary are shown, not felt"
            )
        warnings.extend(self._warned.values())
        extra = {
            "warnings": tuple(warnings),
            "holding": self.holding,
            "no_depth_count": gaze.no_depth_count,
            "gaze_dropped_old": gaze.dropped_old_samples,
            "operator": self.operator_kind,
            "gaze_samples": gaze.samples_processed,
            **section_times((self._haptic_clock, self._gaze_clock, self._robot_clock)),
        }
        extra["intent_model"] = self._intent.info
        seed = self._sim.scene_seed
        if seed is not None:
            extra["scene_seed"] = seed  # the console rebuilds its scene on a change
        return Snapshot(
            t_s=self._now_s,
            simulated=bool(self._devices.simulated),
            task=p.task,
            mode=p.mode,
            intent_adjusted=p.intent_adjusted,
            trial_state=trial.state,
            trial_number=trial.number,
            trial_elapsed_s=trial.elapsed_s(self._now_s),
            attempts=trial.attempts,
            failure_reason=trial.failure_reason,
            **gaze.snapshot_fields(),
            scaled_confidence=r.scaled_confidence if r is not None else -1.0,
            guidance_gain=(r.guidance_gain if r is not None and not self.holding else 0.0),
            tool_world_m=tuple(tool),
            stylus_world_m=r.stylus_world_m if r is not None else NAN3,
            proxy_world_m=r.proxy_world_m if r is not None else NAN3,
            force_device_n=self._safety.force_device_n,
            force_average_n=(r.average_force_n if r is not None and not self.holding else 0.0),
            guidance_force_world_n=(
                r.guidance_force_world_n if r is not None and not self.holding else ZERO3
            ),
            boundary_set=_bd(bset),
            boundary_rendered=_bd(brend),
            approach_axis_world=r.approach_axis_world if r is not None else (0.0, 0.0, 1.0),
            estop=self._safety.estop,
            faults=self.faults(),
            loops=self.loop_stats(),
            qpos=self._sim.qpos(),
            intent_model_synthetic=self._intent.synthetic,
            extra=extra,
        )

    # ---- tasks ------------------------------------------------------------------------

    def _run(self, clock: TaskClock, name: str, fn, now_s: float) -> None:
        clock.begin(now_s)
        t0 = time.perf_counter()
        try:
            fn(now_s)
        except Exception as exc:  # noqa: BLE001 - any fault -> safe state, shown and logged
            self._safety.fault(name, exc, now_s)
        clock.end(time.perf_counter() - t0)

    def _haptic_step(self, now_s: float) -> None:
        dev = self._devices.haptic
        try:
            s = dev.read()
        except DeviceDisconnected as exc:
            self._safety.fault("haptic", exc, now_s)  # writes the zero force
            return
        if not (finite3(s.pos_device_m) and finite3(s.vel_device_m_s)):
            # A device fault (latched until Rearm), not data the controller may step on.
            raise ValueError(
                f"stylus sample not finite: pos_device_m={s.pos_device_m!r}, "
                f"vel_device_m_s={s.vel_device_m_s!r}"
            )
        self._stylus = s
        # Written so that a NaN timestamp counts as stale (NaN compares False).
        safety = self._safety
        safety.stylus_stale = not ((now_s - s.t_s) <= self._cfg.stylus_max_age_s)
        if s.button_close and not self._last_button and self._trial.running:
            self._trial.count_attempt(now_s, "operator", "close button, attempt")
        self._last_button = s.button_close
        holding = safety.holding
        if holding:
            # Zero first: the controller below may still fault, the hand must not feel it.
            safety.write_zero_force()
        r = self._assist.step(
            t_s=now_s,
            dt_s=self._dt_s,
            stylus=s,
            target_world_m=self._gaze.target_world_m,
            confidence=self._gaze.confidence,
        )
        self._result = r
        if holding:
            # The step above ran (it keeps the proxy and ramps alive) but zero was
            # rendered: its force-change limit must start from zero at the re-arm.
            safety.notify_rendered(ZERO3)
        else:
            f = r.force_device_n
            if not finite3(f):
                raise ValueError(f"controller produced a non-finite force {f!r}")
            safety.write_force((float(f[0]), float(f[1]), float(f[2])))
            self._robot.keep_held_command_allowed(now_s, r, self._commands.params.mode)
        if self._recorder is not None:
            self._recorder.haptic(
                haptic_row(now_s, s, r, safety.force_device_n, holding, self._commands.params.mode)
            )

    def _gaze_step(self, now_s: float) -> None:
        st = self._robot.state
        tool = st.tool_pos_world_m if st is not None else None
        self._gaze.step(now_s, tool_world_m=tool)

    def _robot_step(self, now_s: float) -> None:
        self._robot.step(
            now_s,
            holding=self.holding,
            result=self._result,
            stylus=self._stylus,
            mode=self._commands.params.mode,
        )

    def _monitor_step(self, now_s: float) -> None:
        if not self._trial.running:
            return
        verdict = self._sim.verdict(now_s)
        if verdict is None:
            return
        success, reason = verdict
        self._trial.close(now_s, "succeeded" if success else "failed", reason, who="monitor")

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
