"""The runtime's public handle: what the console (and tests, and headless tools) may use.

The console never touches controller or simulation state. It reads immutable
:class:`Snapshot` objects (published on every new gaze sample and at least at
``publish_rate_hz``, 100 Hz by default) and sends :class:`Command` objects, which the
core applies at a tick boundary. Parameter writes
are validated here first (:class:`ParamsUpdate`), so an out-of-range value is refused
whole, before anything is queued.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

AssistMode = Literal["none", "guidance", "boundary"]
TaskName = Literal["grasping", "cutting"]
TrialState = Literal["idle", "running", "succeeded", "failed", "stopped"]


def _vec3(lo: float, hi: float):
    return Annotated[list[Annotated[float, Field(ge=lo, le=hi)]], Field(min_length=3, max_length=3)]


class TunableParams(BaseModel):
    """Everything a supervisor may tune live. Units in the names; ranges are the
    paper's (SPEC sections 5-7) or the device's limits."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: TaskName = "grasping"
    mode: AssistMode = "boundary"
    intent_adjusted: bool = True
    # initial (task preset) boundary parameters, before adjustment by confidence
    bottom_radius_m: float = Field(0.03, ge=0.01, le=0.07)
    height_m: float = Field(0.05, ge=0.0, le=0.15)
    wall_angle_deg: float = Field(60.0, ge=5.0, le=85.0)
    threshold: float = Field(0.6, gt=0.0, lt=1.0)
    max_adjust_bottom_radius_m: float = Field(-0.02, ge=-0.06, le=0.06)
    max_adjust_height_m: float = Field(0.05, ge=-0.15, le=0.15)
    max_adjust_wall_angle_deg: float = Field(25.0, ge=-80.0, le=80.0)
    sigma: float = Field(0.4, ge=0.05, le=1.0)
    d: _vec3(0.0, 1.0) = Field(default_factory=lambda: [0.3, 0.3, 1.0])
    boundary_stiffness_n_per_m: float = Field(300.0, ge=0.0, le=400.0)
    guidance_force_cap_n: float = Field(0.5, ge=0.0, le=3.3)


class ParamsUpdate(BaseModel):
    """A partial update of :class:`TunableParams` (PUT /api/params). Every field is
    optional; the same ranges apply; unknown fields are refused."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: TaskName | None = None
    mode: AssistMode | None = None
    intent_adjusted: bool | None = None
    bottom_radius_m: float | None = Field(None, ge=0.01, le=0.07)
    height_m: float | None = Field(None, ge=0.0, le=0.15)
    wall_angle_deg: float | None = Field(None, ge=5.0, le=85.0)
    threshold: float | None = Field(None, gt=0.0, lt=1.0)
    max_adjust_bottom_radius_m: float | None = Field(None, ge=-0.06, le=0.06)
    max_adjust_height_m: float | None = Field(None, ge=-0.15, le=0.15)
    max_adjust_wall_angle_deg: float | None = Field(None, ge=-80.0, le=80.0)
    sigma: float | None = Field(None, ge=0.05, le=1.0)
    d: _vec3(0.0, 1.0) | None = None
    boundary_stiffness_n_per_m: float | None = Field(None, ge=0.0, le=400.0)
    guidance_force_cap_n: float | None = Field(None, ge=0.0, le=3.3)

    def apply_to(self, params: TunableParams) -> TunableParams:
        changes = self.model_dump(exclude_none=True)
        return TunableParams.model_validate({**params.model_dump(), **changes})


# ---- commands (console -> core), applied at a tick boundary -------------------------


@dataclass(frozen=True)
class SetParams:
    update: ParamsUpdate
    who: str = "unknown"


@dataclass(frozen=True)
class StartTrial:
    who: str = "unknown"
    seed: int | None = None


@dataclass(frozen=True)
class StopTrial:
    who: str = "unknown"


@dataclass(frozen=True)
class ResetTrial:
    who: str = "unknown"


@dataclass(frozen=True)
class MarkOutcome:
    success: bool
    who: str = "unknown"
    reason: str | None = None


@dataclass(frozen=True)
class CountAttempt:
    who: str = "unknown"


@dataclass(frozen=True)
class EStop:
    who: str = "unknown"


@dataclass(frozen=True)
class Rearm:
    who: str = "unknown"


@dataclass(frozen=True)
class OperatorInput:
    """A person at a browser acting as the operator: gaze from the mouse over the
    camera image (image px) and/or a stylus displacement (device frame, metres)."""

    gaze_x_px: float | None = None
    gaze_y_px: float | None = None
    stylus_delta_device_m: tuple[float, float, float] | None = None
    close: bool | None = None


OperatorKind = Literal["simulated", "person"]


@dataclass(frozen=True)
class SetOperator:
    """Who operates in a simulation: the simulated eye and hand, or a person at a
    browser (mouse = gaze, keyboard/drag/gamepad = stylus, via :class:`OperatorInput`).
    The current kind is reported in ``Snapshot.extra["operator"]``."""

    kind: OperatorKind
    who: str = "unknown"


@dataclass(frozen=True)
class SetIntentModel:
    """Make a model file (its JSON text) the active intent model. The sender validates
    it first (``app.server.intent_models``); the core parses it again, checks it against
    its gaze rate and unit, and keeps the old model if it is refused. The result is in
    ``Snapshot.extra["intent_model"]`` (see :func:`intent_model_info`)."""

    model_json: str
    name: str = "uploaded model"
    who: str = "unknown"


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


class RuntimeHandle(Protocol):
    """What the console holds. All methods are thread-safe and never block the core."""

    def snapshot(self) -> Snapshot: ...
    def params(self) -> TunableParams: ...
    def submit(self, command: Command) -> None: ...
    def camera_frame(self) -> tuple[float, np.ndarray] | None: ...  # (t_s, HxWx3 uint8)
    def close(self) -> None: ...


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
