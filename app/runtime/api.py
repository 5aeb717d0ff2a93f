"""The runtime's public handle: what the console (and tests, and headless tools) may use.

The console never touches controller or simulation state. It reads immutable
:class:`Snapshot` objects (published on every new gaze sample and at least at
``publish_rate_hz``, 100 Hz by default) and sends :class:`Command` objects, which the
core applies at a tick boundary. Parameter writes are checked against the runtime's
:class:`~app.runtime.params.ParamSchema` (``param_schema()``, derived from its controller
config) before anything is queued, so an out-of-range value is refused whole.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, get_args

import numpy as np

from app.runtime.params import (
    AssistMode,
    ParamSchema,
    ParamsOutOfRange,
    ParamsUpdate,
    TaskName,
    TunableParams,
)

__all__ = [
    "AssistMode",
    "CoreUnavailable",
    "ParamSchema",
    "ParamsOutOfRange",
    "ParamsUpdate",
    "TaskName",
    "TunableParams",
]

# succeeded/failed: the verdict on the participant; stopped: a person stopped it;
# paused: an e-stop stopped its clock (a re-arm resumes it); aborted: an e-stop or a
# fault ended it (never the participant's failure)
TrialState = Literal["idle", "running", "paused", "succeeded", "failed", "stopped", "aborted"]
EStopTrialAction = Literal["pause", "abort"]
RearmTrialAction = Literal["resume", "restart"]


# ---- commands (console -> core), applied at a tick boundary -------------------------
#
# Every command checks its own fields when it is made (``__post_init__``: a ValueError
# naming the field), so whatever builds one -- the HTTP API, the console's panel, a
# study script -- cannot hand the core a value it would choke on (a seed that overflows
# the snapshot, a NaN gaze, a megabyte of "reason"). The API checks the same ranges
# first, to answer 422 naming the field.

SEED_LIMIT = 2**31  # scene seeds and ids: 0 <= value < 2**31 (the simulation's seeds)
WHO_MAX_CHARS = 200
REASON_MAX_CHARS = 200
MODEL_NAME_MAX_CHARS = 200
MODEL_JSON_MAX_CHARS = 1_000_000  # app.server.intent_models.MAX_MODEL_BYTES
GAZE_PX_LIMIT = 10_000.0  # |gaze_x_px|, |gaze_y_px| on the camera image
STYLUS_DELTA_LIMIT_M = 0.05  # per axis, per message


def _check_text(owner: str, name: str, value: Any, max_chars: int, *, optional=False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, str):
        raise ValueError(f"{owner}.{name}: must be text, got {type(value).__name__}")
    if len(value) > max_chars:
        raise ValueError(f"{owner}.{name}: at most {max_chars} characters, got {len(value)}")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{owner}.{name}: not valid Unicode text (lone surrogate)") from None


def _check_id(owner: str, name: str, value: Any) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{owner}.{name}: must be a whole number, got {type(value).__name__}")
    if not 0 <= value < SEED_LIMIT:
        raise ValueError(f"{owner}.{name}: must be in 0..{SEED_LIMIT - 1}, got {value}")


def _check_choice(owner: str, name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"{owner}.{name}: must be one of {', '.join(allowed)}; got {value!r}")


def _check_number(owner: str, name: str, value: Any, limit: float) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{owner}.{name}: must be a number, got {type(value).__name__}")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v) or abs(v) > limit:
        raise ValueError(f"{owner}.{name}: must be finite and within +-{limit:g}")


def _check_bool(owner: str, name: str, value: Any, *, optional=False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, bool):
        raise ValueError(f"{owner}.{name}: must be true or false, got {type(value).__name__}")


@dataclass(frozen=True)
class SetParams:
    update: ParamsUpdate
    who: str = "unknown"

    def __post_init__(self) -> None:
        if not isinstance(self.update, ParamsUpdate):
            raise ValueError(f"SetParams.update: must be a ParamsUpdate, got {self.update!r:.80}")
        _check_text("SetParams", "who", self.who, WHO_MAX_CHARS)


@dataclass(frozen=True)
class StartTrial:
    """Start a trial; ``seed``: lay the scene out anew; ``study_trial_id``: the planned
    trial of the study being recorded that this one runs (its row in study.sqlite)."""

    who: str = "unknown"
    seed: int | None = None
    study_trial_id: int | None = None

    def __post_init__(self) -> None:
        _check_text("StartTrial", "who", self.who, WHO_MAX_CHARS)
        _check_id("StartTrial", "seed", self.seed)
        _check_id("StartTrial", "study_trial_id", self.study_trial_id)


@dataclass(frozen=True)
class StopTrial:
    who: str = "unknown"

    def __post_init__(self) -> None:
        _check_text("StopTrial", "who", self.who, WHO_MAX_CHARS)


@dataclass(frozen=True)
class ResetTrial:
    who: str = "unknown"

    def __post_init__(self) -> None:
        _check_text("ResetTrial", "who", self.who, WHO_MAX_CHARS)


@dataclass(frozen=True)
class MarkOutcome:
    success: bool
    who: str = "unknown"
    reason: str | None = None

    def __post_init__(self) -> None:
        _check_bool("MarkOutcome", "success", self.success)
        _check_text("MarkOutcome", "who", self.who, WHO_MAX_CHARS)
        _check_text("MarkOutcome", "reason", self.reason, REASON_MAX_CHARS, optional=True)


@dataclass(frozen=True)
class CountAttempt:
    who: str = "unknown"

    def __post_init__(self) -> None:
        _check_text("CountAttempt", "who", self.who, WHO_MAX_CHARS)


@dataclass(frozen=True)
class EStop:
    """Zero force, robot holds, latched until :class:`Rearm`. A running trial is paused
    (its clock stops; ``trial="pause"``, the default) or ended as ``aborted``."""

    who: str = "unknown"
    trial: EStopTrialAction = "pause"

    def __post_init__(self) -> None:
        _check_text("EStop", "who", self.who, WHO_MAX_CHARS)
        _check_choice("EStop", "trial", self.trial, get_args(EStopTrialAction))


@dataclass(frozen=True)
class Rearm:
    """Clear the e-stop and latched faults. A paused trial resumes (``trial="resume"``)
    or is ended as ``aborted`` and the same scene starts again as a new trial
    (``"restart"``)."""

    who: str = "unknown"
    trial: RearmTrialAction = "resume"

    def __post_init__(self) -> None:
        _check_text("Rearm", "who", self.who, WHO_MAX_CHARS)
        _check_choice("Rearm", "trial", self.trial, get_args(RearmTrialAction))


@dataclass(frozen=True)
class OperatorInput:
    """A person at a browser acting as the operator: gaze from the mouse over the
    camera image (image px) and/or a stylus displacement (device frame, metres)."""

    gaze_x_px: float | None = None
    gaze_y_px: float | None = None
    stylus_delta_device_m: tuple[float, float, float] | None = None
    close: bool | None = None

    def __post_init__(self) -> None:
        _check_number("OperatorInput", "gaze_x_px", self.gaze_x_px, GAZE_PX_LIMIT)
        _check_number("OperatorInput", "gaze_y_px", self.gaze_y_px, GAZE_PX_LIMIT)
        d = self.stylus_delta_device_m
        if d is not None:
            if not isinstance(d, tuple | list) or len(d) != 3:
                raise ValueError("OperatorInput.stylus_delta_device_m: must be 3 numbers")
            for v in d:
                _check_number("OperatorInput", "stylus_delta_device_m", v, STYLUS_DELTA_LIMIT_M)
        _check_bool("OperatorInput", "close", self.close, optional=True)


OperatorKind = Literal["simulated", "person"]


@dataclass(frozen=True)
class SetOperator:
    """Who operates in a simulation: the simulated eye and hand, or a person at a
    browser (mouse = gaze, keyboard/drag/gamepad = stylus, via :class:`OperatorInput`).
    The current kind is reported in ``Snapshot.extra["operator"]``."""

    kind: OperatorKind
    who: str = "unknown"

    def __post_init__(self) -> None:
        _check_choice("SetOperator", "kind", self.kind, get_args(OperatorKind))
        _check_text("SetOperator", "who", self.who, WHO_MAX_CHARS)


@dataclass(frozen=True)
class SetIntentModel:
    """Make a model file (its JSON text) the active intent model. The sender validates
    it first (``app.server.intent_models``); the core parses it again, checks it against
    its gaze rate and unit, and keeps the old model if it is refused. The result is in
    ``Snapshot.extra["intent_model"]`` (see :func:`intent_model_info`)."""

    model_json: str
    name: str = "uploaded model"
    who: str = "unknown"

    def __post_init__(self) -> None:
        _check_text("SetIntentModel", "model_json", self.model_json, MODEL_JSON_MAX_CHARS)
        _check_text("SetIntentModel", "name", self.name, MODEL_NAME_MAX_CHARS)
        _check_text("SetIntentModel", "who", self.who, WHO_MAX_CHARS)


Command = (
    SetParams
    | StartTrial
    | StopTrial
    | ResetTrial
    | MarkOutcome
    | CountAttempt
    | EStop
    | Rearm
    | OperatorInput
    | SetOperator
    | SetIntentModel
)


class CoreUnavailable(RuntimeError):
    """The core is not running (its process died, or it is being restarted): the command
    was not queued. ``reason`` says why (what the console answers, 503)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


# ---- snapshot (core -> console) ------------------------------------------------------


@dataclass(frozen=True)
class LoopStats:
    name: str
    rate_hz: float  # nominal
    measured_hz: float
    period_p99_ms: float
    overruns: int


@dataclass(frozen=True)
class Snapshot:
    """Latest state of the core, immutable. Positions in the world frame (m) unless the
    name says otherwise. ``simulated`` is True whenever any device is simulated, and
    every view labels the data as simulation then."""

    t_s: float
    simulated: bool
    task: TaskName
    mode: AssistMode
    intent_adjusted: bool
    trial_state: TrialState
    trial_number: int
    trial_elapsed_s: float
    attempts: int
    failure_reason: str | None
    gaze_px: tuple[float, float] | None  # on the camera image (image px); None if lost
    gaze_valid: bool
    fixating: bool
    p_intent: float
    confidence: float  # ci
    scaled_confidence: float  # sci
    guidance_gain: float
    target_world_m: tuple[float, float, float] | None
    tool_world_m: tuple[float, float, float]
    stylus_world_m: tuple[float, float, float]
    proxy_world_m: tuple[float, float, float]
    force_device_n: tuple[float, float, float]
    guidance_force_world_n: tuple[float, float, float]
    boundary_set: dict[str, float]  # what the adjustment asks for (S, H, theta)
    boundary_rendered: dict[str, float]  # what is rendered now (rate-limited)
    approach_axis_world: tuple[float, float, float]
    estop: bool
    faults: tuple[str, ...]
    loops: tuple[LoopStats, ...]
    qpos: np.ndarray | None = None  # simulation joint state, for the scene mirror
    intent_model_synthetic: bool = False
    extra: dict = field(default_factory=dict)
    # moving average of the rendered force's magnitude (N), what the haptic device's
    # continuous rating limits; 0 in the safe state, as every force
    force_average_n: float = 0.0


class RuntimeHandle(Protocol):
    """What the console holds. All methods are thread-safe and never block the core.

    ``snapshot().extra["core"]`` is ``{"alive": bool, "exit_code": int | None,
    "restarts": int, "reason": str | None}``; while the core is dead the snapshot shows
    trial_state ``aborted``, zero force and the fault ``core process died: <reason>``,
    ``submit()`` raises :class:`CoreUnavailable`, and ``restart()`` starts a fresh core
    (e-stopped: a supervisor re-arms it)."""

    def snapshot(self) -> Snapshot: ...
    def params(self) -> TunableParams: ...
    def param_schema(self) -> ParamSchema: ...  # ranges and presets of the running config
    def submit(self, command: Command) -> None: ...  # CoreUnavailable: core not running
    def camera_frame(self) -> tuple[float, np.ndarray] | None: ...  # (t_s, HxWx3 uint8)
    def restart(self) -> None: ...  # a fresh core, e-stopped
    def close(self) -> None: ...
    # the e-stop station's line to the core (app.runtime.station_line), read every tick
    def station_line(self) -> Any: ...


def intent_model_info(snapshot: Snapshot) -> dict:
    """The active intent model as the core reports it in ``extra["intent_model"]``:
    ``name``, ``synthetic``, ``rate_hz``, ``unit``, ``cv_auc``, ``generation`` (counts
    swaps), ``error`` (why the last :class:`SetIntentModel` was refused, else None),
    ``gaze_rate_hz`` and ``gaze_unit`` (what the gaze stream gives the tracker). A core
    that reports none gives the snapshot's synthetic flag only."""
    info = snapshot.extra.get("intent_model") if snapshot.extra else None
    if isinstance(info, dict):
        return dict(info)
    return {
        "name": None,
        "synthetic": snapshot.intent_model_synthetic,
        "rate_hz": None,
        "unit": None,
        "cv_auc": None,
        "generation": 0,
        "error": None,
        "gaze_rate_hz": None,
        "gaze_unit": None,
    }
