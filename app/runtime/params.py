"""What a supervisor may set live, and within what: derived from the controller's config.

:class:`ParamSchema` is built from a :class:`~app.config.controller.ControllerConfig`
(the one source of truth): the allowed range of every tunable parameter (S/H/theta from
``ranges``, each maximum adjustment within the width of its range, stiffness and force
caps within the haptic device's limits), the task presets and the paper's 8 parameter
sets, and the defaults a runtime starts with. The HTTP API's 422 answers, the console's
sliders and preset menu, and the core's own check of every update all read it.

The task rule (:meth:`ParamSchema.apply`): switching the task applies that task's
preset boundary (``controller.tasks.<task>.parameter_set``: cutting set 2, grasping set
5); explicit S/H/theta values, in the same update or later, are kept until the next task
switch or preset.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from app.config.controller import ControllerConfig

AssistMode = Literal["none", "guidance", "boundary"]
TaskName = Literal["grasping", "cutting"]

BOUNDARY_KEYS = ("bottom_radius_m", "height_m", "wall_angle_deg")


Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec3Finite = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class TunableParams(BaseModel):
    """Everything a supervisor may tune live (units in the names). The field defaults
    are the embedded controller defaults for grasping; the allowed ranges are not here
    but in :class:`app.runtime.params.ParamSchema`, derived from the controller config
    the system runs with (so a config that narrows a range narrows what is accepted)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: TaskName = "grasping"
    mode: AssistMode = "boundary"
    intent_adjusted: bool = True
    # initial (task preset) boundary parameters, before adjustment by confidence
    bottom_radius_m: Finite = 0.03
    height_m: Finite = 0.05
    wall_angle_deg: Finite = 60.0
    threshold: Finite = 0.6
    max_adjust_bottom_radius_m: Finite = -0.02
    max_adjust_height_m: Finite = 0.05
    max_adjust_wall_angle_deg: Finite = 25.0
    sigma: Finite = 0.4
    d: Vec3Finite = Field(default_factory=lambda: [0.3, 0.3, 1.0])
    boundary_stiffness_n_per_m: Finite = 300.0
    guidance_force_cap_n: Finite = 0.5


class ParamsUpdate(BaseModel):
    """A partial update of :class:`TunableParams` (PUT /api/params). Every field is
    optional; unknown fields are refused; ranges are checked by the runtime's
    :class:`~app.runtime.params.ParamSchema` (``ParamSchema.apply``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: TaskName | None = None
    mode: AssistMode | None = None
    intent_adjusted: bool | None = None
    bottom_radius_m: Finite | None = None
    height_m: Finite | None = None
    wall_angle_deg: Finite | None = None
    threshold: Finite | None = None
    max_adjust_bottom_radius_m: Finite | None = None
    max_adjust_height_m: Finite | None = None
    max_adjust_wall_angle_deg: Finite | None = None
    sigma: Finite | None = None
    d: Vec3Finite | None = None
    boundary_stiffness_n_per_m: Finite | None = None
    guidance_force_cap_n: Finite | None = None


class ParamsOutOfRange(ValueError):
    """A tunable parameter outside its allowed range; ``problems`` lists
    ``{"field", "value", "allowed", "msg"}`` per offending field."""

    def __init__(self, problems: list[dict[str, Any]]) -> None:
        self.problems = problems
        super().__init__(
            "; ".join(f"{p['field']} = {p['value']!r}: allowed {p['allowed']}" for p in problems)
        )


@dataclass(frozen=True)
class ParamRange:
    """``lo <= value <= hi`` (strict where ``*_open``); ``per_item`` for a vector field."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    per_item: int = 0  # > 0: the field is a list of this many values, each in range
    note: str = ""  # where the limit comes from, e.g. "Geomagic Touch limit"

    def contains(self, value: float) -> bool:
        v = float(value)
        if not math.isfinite(v):
            return False
        lo_ok = v > self.lo if self.lo_open else v >= self.lo
        hi_ok = v < self.hi if self.hi_open else v <= self.hi
        return lo_ok and hi_ok

    def allowed(self) -> str:
        lo = f"{'>' if self.lo_open else '>='} {self.lo:g}"
        hi = f"{'<' if self.hi_open else '<='} {self.hi:g}"
        text = f"{lo} and {hi}" + (f" ({self.note})" if self.note else "")
        return f"{self.per_item} values, each {text}" if self.per_item else text

    def to_json(self) -> dict[str, Any]:
        return {
            "min": self.lo,
            "max": self.hi,
            "min_exclusive": self.lo_open,
            "max_exclusive": self.hi_open,
            "items": self.per_item or None,
            "allowed": self.allowed(),
        }


@dataclass(frozen=True)
class BoundaryPreset:
    """A named boundary (S, H, theta, SI); ``task`` set for a task preset (choosing it
    also chooses the task, and so the task's preset)."""

    label: str
    bottom_radius_m: float
    height_m: float
    wall_angle_deg: float
    task: str | None = None
    parameter_set: int | None = None

    def update(self) -> ParamsUpdate:
        if self.task is not None:
            return ParamsUpdate(task=self.task, **self.values())
        return ParamsUpdate(**self.values())

    def values(self) -> dict[str, float]:
        return {
            "bottom_radius_m": self.bottom_radius_m,
            "height_m": self.height_m,
            "wall_angle_deg": self.wall_angle_deg,
        }


@dataclass(frozen=True)
class ParamSchema:
    """Ranges, presets and defaults of the tunable parameters; see the module docstring."""

    ranges: Mapping[str, ParamRange]
    task_presets: Mapping[str, BoundaryPreset]
    parameter_sets: Mapping[int, BoundaryPreset]
    defaults: Mapping[str, Any] = field(default_factory=dict)  # all but the boundary

    @classmethod
    def from_controller_config(cls, cfg: ControllerConfig) -> ParamSchema:
        rg, dev, ren, ma = cfg.ranges, cfg.device, cfg.rendering, cfg.max_adjust
        s, h, th = rg.bottom_radius_m, rg.height_m, rg.wall_angle_deg
        ranges = {
            "bottom_radius_m": ParamRange(*s),
            "height_m": ParamRange(*h),
            "wall_angle_deg": ParamRange(*th),
            "threshold": ParamRange(0.0, 1.0, lo_open=True, hi_open=True),
            # an adjustment larger than its range is wider would only ever clamp
            "max_adjust_bottom_radius_m": ParamRange(-(s[1] - s[0]), s[1] - s[0]),
            "max_adjust_height_m": ParamRange(-(h[1] - h[0]), h[1] - h[0]),
            "max_adjust_wall_angle_deg": ParamRange(-(th[1] - th[0]), th[1] - th[0]),
            "sigma": ParamRange(0.05, 1.0),
            "d": ParamRange(0.0, 1.0, per_item=3),
            "boundary_stiffness_n_per_m": ParamRange(
                0.0, dev.max_stiffness_n_per_m, note=f"{dev.name} limit"
            ),
            # the guidance force is held for seconds: the device's continuous rating
            "guidance_force_cap_n": ParamRange(
                0.0, dev.continuous_force_n, note=f"{dev.name} continuous limit"
            ),
        }
        sets = {
            n: BoundaryPreset(
                f"set {n}: theta {b.wall_angle_deg:g} deg, H {100 * b.height_m:g} cm, "
                f"S {100 * b.bottom_radius_m:g} cm",
                b.bottom_radius_m,
                b.height_m,
                b.wall_angle_deg,
                parameter_set=n,
            )
            for n, b in sorted(cfg.parameter_sets.items())
        }
        tasks = {}
        for task, preset in cfg.tasks.items():
            b = cfg.parameter_sets[preset.parameter_set]
            tasks[task] = BoundaryPreset(
                f"task: {task} (set {preset.parameter_set})",
                b.bottom_radius_m,
                b.height_m,
                b.wall_angle_deg,
                task=task,
                parameter_set=preset.parameter_set,
            )
        sigma = cfg.sigma
        defaults = {
            "threshold": cfg.threshold,
            "max_adjust_bottom_radius_m": ma.bottom_radius_m,
            "max_adjust_height_m": ma.height_m,
            "max_adjust_wall_angle_deg": ma.wall_angle_deg,
            # the live slider is one sigma for all axes; a config with per-axis values
            # starts from their mean
            "sigma": float(sigma[0]) if len(set(sigma)) == 1 else float(sum(sigma) / 3.0),
            "d": [float(x) for x in cfg.d],
            "boundary_stiffness_n_per_m": ren.boundary_stiffness_n_per_m,
            "guidance_force_cap_n": ren.guidance_force_cap_n,
        }
        return cls(ranges=ranges, task_presets=tasks, parameter_sets=sets, defaults=defaults)

    # ---- use ------------------------------------------------------------------------

    def initial(self, task: str, **changes: Any) -> TunableParams:
        """The parameters a runtime starts with for ``task``: the config's defaults and
        the task's preset boundary, then ``changes`` (checked)."""
        preset = self._preset(task)
        params = TunableParams(task=task, **self.defaults, **preset.values()).model_copy(
            update=changes
        )
        params = TunableParams.model_validate(params.model_dump())
        self.check(params)
        return params

    def apply(self, params: TunableParams, update: ParamsUpdate) -> TunableParams:
        """``params`` after ``update``, with the task rule, checked against the ranges
        (:class:`ParamsOutOfRange` if not; nothing is changed then)."""
        changes = update.model_dump(exclude_none=True)
        base = params.model_dump()
        task = changes.get("task")
        if task is not None and task != params.task:
            base.update(self._preset(task).values())  # the new task's preset boundary
        new = TunableParams.model_validate({**base, **changes})
        self.check(new)
        return new

    def check(self, params: TunableParams) -> None:
        """Raise :class:`ParamsOutOfRange` naming every field out of its range."""
        problems = []
        for name, r in self.ranges.items():
            value = getattr(params, name)
            items = list(value) if r.per_item else [value]
            if (r.per_item and len(items) != r.per_item) or not all(map(r.contains, items)):
                problems.append(
                    {
                        "field": name,
                        "value": value,
                        "allowed": r.allowed(),
                        "msg": f"{name} out of range",
                    }
                )
        if problems:
            raise ParamsOutOfRange(problems)

    def presets(self) -> list[BoundaryPreset]:
        """Task presets first, then the parameter sets (the console's menu)."""
        return [*self.task_presets.values(), *self.parameter_sets.values()]

    def _preset(self, task: str) -> BoundaryPreset:
        if task not in self.task_presets:
            raise ValueError(f"task {task!r}: have {sorted(self.task_presets)}")
        return self.task_presets[task]

    def to_json(self) -> dict[str, Any]:
        """``GET /api/params/schema``: ranges, task presets, parameter sets, defaults."""

        def preset(p: BoundaryPreset) -> dict[str, Any]:
            return {"label": p.label, "parameter_set": p.parameter_set, **p.values()}

        return {
            "ranges": {k: r.to_json() for k, r in self.ranges.items()},
            "task_presets": {t: preset(p) for t, p in self.task_presets.items()},
            "parameter_sets": {str(n): preset(p) for n, p in self.parameter_sets.items()},
            "defaults": dict(self.defaults),
        }


def default_schema() -> ParamSchema:
    """The schema of the embedded controller defaults."""
    return ParamSchema.from_controller_config(ControllerConfig())
