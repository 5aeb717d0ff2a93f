"""The core's command side: the queue the console fills and what each command does
when the core drains it at a tick edge (e-stop, re-arm, parameters, trials, operator,
intent model). The live :class:`~app.runtime.api.TunableParams` live here, because only
a command changes them.

The core builds one :class:`CoreCommands` from its parts (safe state, trial book,
simulation link, tasks) and calls :meth:`CoreCommands.drain` first in every tick.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

from app.devices.base import DeviceSet
from app.runtime.api import (
    CountAttempt,
    EStop,
    MarkOutcome,
    OperatorInput,
    Rearm,
    ResetTrial,
    SetIntentModel,
    SetOperator,
    SetParams,
    StartTrial,
    StopTrial,
    TunableParams,
)
from app.runtime.gaze_task import GazeTask
from app.runtime.intent_slot import IntentModelSlot
from app.runtime.params import ParamSchema
from app.runtime.ports import AssistPort
from app.runtime.robot_task import RobotTask
from app.runtime.safety import SafeState
from app.runtime.sim_link import SimLink
from app.runtime.trial_book import TrialBook

MAX_QUEUED_COMMANDS = 1000
SEED_LIMIT = 2**31  # scene seeds: 0 <= seed < 2**31 (the API's range, checked again here)

EventFn = Callable[[float, str, str, str], None]
WarnFn = Callable[[str, str], None]


def check_seed(seed: object) -> None:
    """Raise ValueError unless ``seed`` is None or an int in ``[0, SEED_LIMIT)``."""
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"seed must be an integer, not {type(seed).__name__}")
    if not 0 <= seed < SEED_LIMIT:
        shown = str(seed) if seed.bit_length() < 64 else f"an integer of {seed.bit_length()} bits"
        raise ValueError(f"seed must be in [0, 2**31), got {shown}")


class CoreCommands:
    """Queues commands (thread-safe) and applies them to the core's parts, in order."""

    def __init__(
        self,
        *,
        devices: DeviceSet,
        schema: ParamSchema,
        params: TunableParams,
        assist: AssistPort,
        safety: SafeState,
        robot: RobotTask,
        trial: TrialBook,
        sim: SimLink,
        gaze: GazeTask,
        intent: IntentModelSlot,
        event: EventFn,
        warn_once: WarnFn,
    ) -> None:
        self._devices = devices
        self._schema = schema
        self.params = params  # the live parameters (only SetParams changes them)
        self._assist = assist
        self._safety = safety
        self._robot = robot
        self._trial = trial
        self._sim = sim
        self._world = sim.world
        self._monitor = sim.monitor
        self._gaze = gaze
        self._intent = intent
        self._event = event
        self._warn_once = warn_once
        self._queue: deque = deque()  # append/popleft are atomic: safe from any thread

    def submit(self, command: Any) -> None:
        """Queue a command; it is applied at the start of the next tick. Thread-safe."""
        if len(self._queue) >= MAX_QUEUED_COMMANDS and not isinstance(command, EStop):
            raise RuntimeError(f"command queue full ({MAX_QUEUED_COMMANDS}); core not ticking?")
        self._queue.append(command)

    def drain(self, now_s: float) -> None:
        q = self._queue
        while q:
            cmd = q.popleft()
            try:
                self._apply(cmd, now_s)
            except Exception as exc:  # noqa: BLE001 - a bad command must not stop the loop
                # It may have half-applied: the safe state until a person re-arms.
                name = type(cmd).__name__
                self._safety.latch(f"command:{name}", f"command {name} refused: {exc}", now_s)

    def _apply(self, cmd: Any, now_s: float) -> None:
        if isinstance(cmd, EStop):
            self._safety.engage_estop(now_s, cmd.who)
            if cmd.trial == "abort":
                self._trial.abort(now_s, f"e-stop by {cmd.who}", who=cmd.who)
            else:
                self._trial.pause(now_s, f"e-stop by {cmd.who}", who=cmd.who)
        elif isinstance(cmd, Rearm):
            self._safety.rearm()
            self._robot.restart_limiter()
            self._event(now_s, "rearm", cmd.who, cmd.trial)
            if self._trial.state == "paused" and cmd.trial == "restart":
                self._trial.abort(now_s, "e-stop; restarted at re-arm", who=cmd.who)
                self._start_trial(now_s, cmd.who, self._sim.scene_seed)
            elif self._trial.state == "paused":
                paused_s = self._trial.resume(now_s, who=cmd.who)
                if self._monitor is not None:
                    self._monitor.extend_timeout(paused_s)  # paused time is not trial time
        elif isinstance(cmd, SetParams):
            # the same rule and ranges as the handle and the API checked (task preset)
            new = self._schema.apply(self.params, cmd.update)
            changes = cmd.update.model_dump(exclude_none=True)
            self._assist.set_params(new)
            self.params = new
            self._event(now_s, "params", cmd.who, repr(changes))
        elif isinstance(cmd, StartTrial):
            check_seed(cmd.seed)  # before anything changes: the trial stays as it is
            self._trial.close_if_open(now_s, "stopped", "restarted", who=cmd.who)
            self._start_trial(now_s, cmd.who, cmd.seed, study_trial_id=cmd.study_trial_id)
        elif isinstance(cmd, StopTrial):
            self._trial.close_if_open(now_s, "stopped", None, who=cmd.who)
        elif isinstance(cmd, MarkOutcome):
            self._trial.mark_outcome(now_s, cmd.success, cmd.reason, who=cmd.who)
        elif isinstance(cmd, CountAttempt):
            self._trial.count_attempt(now_s, cmd.who)
        elif isinstance(cmd, ResetTrial):
            self._trial.close_if_open(now_s, "stopped", "reset", who=cmd.who)
            self._reset_pipeline()
            self._sim.reset_world()
            self._trial.reset()
            self._event(now_s, "reset", cmd.who, "")
        elif isinstance(cmd, OperatorInput):
            self._sim.operator_input(cmd)
        elif isinstance(cmd, SetOperator):
            before = self._sim.operator_kind
            self._sim.set_operator(cmd, now_s)
            if self._sim.operator_kind != before:
                self._gaze.switch_source(now_s)  # another eye: filters start afresh
        elif isinstance(cmd, SetIntentModel):
            self._event(now_s, *self._intent.apply(cmd))
        else:
            raise TypeError(f"unknown command type {type(cmd).__name__}")

    def _start_trial(
        self, now_s: float, who: str, seed: int | None, *, study_trial_id: int | None = None
    ) -> None:
        if seed is not None and self._world is not None:
            # a new scene (or the same one laid out again): the world rebuilds itself
            self._reset_pipeline()
            self._sim.new_scene(seed)
        else:
            self._sim.restart_monitor(now_s)
        info = {
            # the trial's scene seed: the new one, or the world's own
            "seed": seed if seed is not None else self._sim.scene_seed,
            "simulated": bool(self._devices.simulated),
            "params": self.params.model_dump(),
        }
        if study_trial_id is not None:  # the planned trial of the recorded study
            info["trial_id"] = study_trial_id
        self._trial.start(now_s, who, info)

    def _reset_pipeline(self) -> None:
        """Gaze filters, assist state and the robot's limiter start afresh."""
        self._gaze.reset()
        self._assist.reset()
        self._robot.restart_limiter()
