"""The controller's config: the paper's defaults (SPEC 5-7) as validated field defaults.

``configs/controller.yaml`` restates every default (a test checks they agree). Paper
tables list boundary parameters as (theta deg, H cm, S cm); here they are SI:
``wall_angle_deg``, ``height_m``, ``bottom_radius_m``. A value outside its range, or a
rendering value above the haptic device's limits, fails at load with the key, the value
and what is allowed.

Typical use (the runtime)::

    cfg = load_config(ControllerConfig, CONFIG_DIR / "controller.yaml")
    settings = cfg.assist_settings("grasping", **overrides_from_tunable_params)
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from app.config.base import ConfigModel
from app.controller.adjust import (
    PAPER_MAX_ADJUST,
    PAPER_RANGES,
    PAPER_RATES,
    BoundaryAdjust,
    BoundaryRanges,
    BoundaryRates,
)
from app.controller.assist import AssistSettings
from app.controller.boundary import BoundaryParams
from app.controller.force_limits import ForceLimitSettings
from app.controller.workspace import WorkspaceMapping

Float3 = Annotated[tuple[float, float, float], Field()]

# the paper's numbers live once, in the controller's defaults (app.controller.adjust);
# the config's defaults are those
S_RANGE_M = PAPER_RANGES.bottom_radius_m
H_RANGE_M = PAPER_RANGES.height_m
THETA_RANGE_DEG = PAPER_RANGES.wall_angle_deg


class BoundarySet(ConfigModel):
    """One boundary parameter set (SI units), within the paper's ranges."""

    bottom_radius_m: float = Field(ge=S_RANGE_M[0], le=S_RANGE_M[1])
    height_m: float = Field(ge=H_RANGE_M[0], le=H_RANGE_M[1])
    wall_angle_deg: float = Field(ge=THETA_RANGE_DEG[0], le=THETA_RANGE_DEG[1])

    def params(self) -> BoundaryParams:
        return BoundaryParams(
            bottom_radius_m=self.bottom_radius_m,
            height_m=self.height_m,
            wall_angle_deg=self.wall_angle_deg,
        )


def _set(theta_deg: float, h_cm: float, s_cm: float) -> BoundarySet:
    return BoundarySet(
        bottom_radius_m=round(s_cm / 100.0, 6),
        height_m=round(h_cm / 100.0, 6),
        wall_angle_deg=theta_deg,
    )


# Paper's table (theta deg, H cm, S cm).
PAPER_SETS: dict[int, BoundarySet] = {
    1: _set(30, 5, 3),
    2: _set(30, 5, 5),
    3: _set(30, 10, 3),
    4: _set(30, 10, 5),
    5: _set(60, 5, 3),
    6: _set(60, 5, 5),
    7: _set(60, 10, 3),
    8: _set(60, 10, 5),
}


class TaskPreset(ConfigModel):
    """A task's boundary set and target offset (m, deeper than the gazed surface point).

    ``target_offset_direction`` says along what the offset goes: ``"approach_axis"``
    (SPEC 4's literal wording: along the approach axis) or ``"view_ray"`` (along the ray
    from the camera through the gazed point). The gaze lands on the surface the camera
    sees, so for a ball seen from an oblique camera the centre lies one radius further
    along that ray, not one radius below the point along world up (2-3 cm off in the
    simulated scene); "view_ray" is what makes SPEC 4's intent -- the fingers close
    around the ball's centre -- come true. It needs the camera position; without it the
    approach axis is used.
    """

    parameter_set: int = Field(ge=1, le=8)
    target_offset_m: float = Field(0.0, ge=0.0, le=0.2)
    target_offset_direction: Literal["approach_axis", "view_ray"] = "approach_axis"
    approach_axis_world: Float3 = (0.0, 0.0, 1.0)

    @field_validator("approach_axis_world")
    @classmethod
    def _axis(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        n = math.sqrt(sum(x * x for x in v))
        if not math.isfinite(n) or n < 1e-9:
            raise ValueError(f"approach axis {v!r} must be a non-zero finite 3-vector")
        return v


class Ranges(ConfigModel):
    """(min, max) of each boundary parameter after adjustment (SPEC 6)."""

    bottom_radius_m: tuple[float, float] = S_RANGE_M
    height_m: tuple[float, float] = H_RANGE_M
    wall_angle_deg: tuple[float, float] = THETA_RANGE_DEG

    @model_validator(mode="after")
    def _ordered(self) -> Ranges:
        for name, (lo_lim, hi_lim) in (
            ("bottom_radius_m", (0.0, 0.5)),
            ("height_m", (0.0, 0.5)),
            ("wall_angle_deg", (0.0, 90.0)),
        ):
            lo, hi = getattr(self, name)
            if not (lo_lim <= lo <= hi <= hi_lim) or (name == "wall_angle_deg" and lo <= 0):
                raise ValueError(
                    f"ranges.{name} = [{lo}, {hi}]: need {lo_lim} <= min <= max <= {hi_lim}"
                )
        return self


class MaxAdjust(ConfigModel):
    """Signed adjustment of each parameter at sci = 1 (SPEC 7)."""

    bottom_radius_m: float = Field(PAPER_MAX_ADJUST.bottom_radius_m, ge=-0.06, le=0.06)
    height_m: float = Field(PAPER_MAX_ADJUST.height_m, ge=-0.15, le=0.15)
    wall_angle_deg: float = Field(PAPER_MAX_ADJUST.wall_angle_deg, ge=-80.0, le=80.0)


class RateLimits(ConfigModel):
    """How fast what is rendered may follow what is set (per second)."""

    bottom_radius_m_per_s: float = Field(PAPER_RATES.bottom_radius_m_per_s, gt=0.0, le=1.0)
    height_m_per_s: float = Field(PAPER_RATES.height_m_per_s, gt=0.0, le=1.0)
    wall_angle_deg_per_s: float = Field(PAPER_RATES.wall_angle_deg_per_s, gt=0.0, le=1000.0)
    guidance_gain_per_s: float = Field(2.0, gt=0.0, le=1000.0)
    target_m_per_s: float = Field(0.1, gt=0.0, le=10.0)
    new_target_distance_m: float = Field(0.03, gt=0.0, le=1.0)
    proxy_max_speed_m_per_s: float = Field(1.0, gt=0.0, le=10.0)
    force_n_per_s: float = Field(500.0, gt=0.0, le=10000.0)
    release_time_s: float = Field(0.05, gt=0.0, le=5.0)


class DeviceLimits(ConfigModel):
    """The haptic device's limits (Geomagic Touch by default)."""

    name: str = "Geomagic Touch"
    peak_force_n: float = Field(3.3, gt=0.0, le=50.0)
    continuous_force_n: float = Field(0.9, gt=0.0, le=50.0)
    # the continuous rating holds for the force's moving average over this window (s)
    continuous_window_s: float = Field(1.0, gt=0.0, le=60.0)

    @model_validator(mode="after")
    def _continuous_within_peak(self) -> DeviceLimits:
        if self.continuous_force_n > self.peak_force_n:
            raise ValueError(
                f"device.continuous_force_n = {self.continuous_force_n!r} exceeds "
                f"device.peak_force_n = {self.peak_force_n!r}"
            )
        return self

    max_stiffness_n_per_m: float = Field(400.0, gt=0.0, le=10000.0)
    max_damping_n_s_per_m: float = Field(4.0, ge=0.0, le=100.0)


class Rendering(ConfigModel):
    """Force rendering, device frame. Checked against ``device`` at load.

    ``stylus_friction_n``: the paper's "small amount of constant friction" on the stylus
    (a constant force against its motion, tapered to zero below
    ``friction_velocity_m_s``, so a stylus at rest feels none); 0.1 N, about a ninth of
    the Touch's continuous rating, is small against the hand and the aids."""

    boundary_stiffness_n_per_m: float = Field(300.0, ge=0.0)
    boundary_damping_n_s_per_m: float = Field(1.0, ge=0.0)
    force_cap_n: float = Field(3.3, gt=0.0)
    guidance_force_cap_n: float = Field(0.5, ge=0.0)
    stylus_friction_n: float = Field(0.1, ge=0.0)
    friction_velocity_m_s: float = Field(0.01, gt=0.0, le=1.0)


class Workspace(ConfigModel):
    """Device frame (OpenHaptics: x right, y up, z toward the operator, m) -> world
    (robot base, z up, m): ``p_world = R (scale * (p_device - device_center)) +
    world_center``.

    ``orientation``: ``camera_aligned`` (default) takes ``R`` from the depth camera the
    operator watches (its configured extrinsics ``T_world_camera``): device x -> the
    image's right, y -> the image's up, z -> toward the camera, so ``d = 1.0`` on device
    z is the depth along the view. The runtime passes the camera's pose when it builds
    the controller, in the simulation and in ``serve`` alike. ``fixed`` uses
    ``R_world_device`` (columns: the world images of device x, y, z; the default maps x
    -> -y, y -> +z, z -> -x), which is also what a caller that gives no camera pose gets
    (controller unit tests, benchmarks). Robot commands are clamped to
    [world_min_m, world_max_m] (a table at z = 0)."""

    orientation: Literal["camera_aligned", "fixed"] = "camera_aligned"
    R_world_device: tuple[Float3, Float3, Float3] = (
        (0.0, 0.0, -1.0),
        (-1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
    )
    scale: Float3 = (4.0, 4.0, 4.0)
    device_center_m: Float3 = (0.0, 0.0, 0.0)
    world_center_m: Float3 = (0.45, 0.0, 0.24)
    device_half_extent_m: Float3 = (0.08, 0.06, 0.035)
    world_min_m: Float3 = (0.31, -0.32, 0.0)
    world_max_m: Float3 = (0.59, 0.32, 0.48)

    @model_validator(mode="after")
    def _valid(self) -> Workspace:
        self.mapping()  # raises ValueError with the reason
        return self

    def mapping(self, T_world_camera: Any = None) -> WorkspaceMapping:
        """The mapping; with ``orientation: camera_aligned`` and a camera pose
        (4x4 ``T_world_camera``, OpenCV camera axes) its rotation follows the camera."""
        kw = dict(
            scale=self.scale,
            device_center_m=self.device_center_m,
            world_center_m=self.world_center_m,
            device_half_extent_m=self.device_half_extent_m,
            world_min_m=self.world_min_m,
            world_max_m=self.world_max_m,
        )
        if self.orientation == "camera_aligned" and T_world_camera is not None:
            T = np.asarray(T_world_camera, dtype=float)
            if T.shape != (4, 4):
                raise ValueError(f"T_world_camera must be 4x4, got shape {T.shape}")
            return WorkspaceMapping.camera_aligned(T[:3, :3], **kw)
        return WorkspaceMapping(R_world_device=self.R_world_device, **kw)


class IntentSettings(ConfigModel):
    """Intent confidence (SPEC 3): the intent tracker's segment (``window_s`` of valid
    samples) and its tracking-loss rule (ci = 0 after more than ``tracking_loss_s``
    without a valid sample; ``restart_after_loss``: the segment refills after one)."""

    window_s: float = Field(2.0, gt=0.0, le=30.0)
    tracking_loss_s: float = Field(0.75, gt=0.0, le=30.0)
    restart_after_loss: bool = False


class ControllerConfig(ConfigModel):
    """The controller's whole config; every default is the paper's value."""

    parameter_sets: dict[int, BoundarySet] = Field(default_factory=lambda: dict(PAPER_SETS))
    tasks: dict[str, TaskPreset] = Field(
        default_factory=lambda: {
            "cutting": TaskPreset(parameter_set=2, target_offset_m=0.0),
            "grasping": TaskPreset(
                parameter_set=5, target_offset_m=0.0335, target_offset_direction="view_ray"
            ),
        }
    )
    ranges: Ranges = Field(default_factory=Ranges)
    max_adjust: MaxAdjust = Field(default_factory=MaxAdjust)
    threshold: float = Field(0.6, gt=0.0, lt=1.0)
    sigma: Float3 = (0.4, 0.4, 0.4)
    d: Float3 = (0.3, 0.3, 1.0)
    rate_limits: RateLimits = Field(default_factory=RateLimits)
    device: DeviceLimits = Field(default_factory=DeviceLimits)
    # After ``device``: its validator checks against the device limits.
    rendering: Rendering = Field(default_factory=Rendering)
    workspace: Workspace = Field(default_factory=Workspace)
    intent: IntentSettings = Field(default_factory=IntentSettings)

    @field_validator("sigma")
    @classmethod
    def _sigma(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        for x in v:
            if not (0.05 <= x <= 1.0):
                raise ValueError(f"sigma = {list(v)}: each value must be in [0.05, 1.0]")
        return v

    @field_validator("d")
    @classmethod
    def _d(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        for x in v:
            if not (0.0 <= x <= 1.0):
                raise ValueError(f"d = {list(v)}: each value must be in [0, 1]")
        return v

    @field_validator("rendering")
    @classmethod
    def _within_device(cls, v: Rendering, info: ValidationInfo) -> Rendering:
        dev = info.data.get("device")
        if dev is None:  # device itself failed; its own error is reported
            return v
        checks = (
            ("boundary_stiffness_n_per_m", v.boundary_stiffness_n_per_m, dev.max_stiffness_n_per_m),
            ("boundary_damping_n_s_per_m", v.boundary_damping_n_s_per_m, dev.max_damping_n_s_per_m),
            ("force_cap_n", v.force_cap_n, dev.peak_force_n),
            ("guidance_force_cap_n", v.guidance_force_cap_n, dev.continuous_force_n),
            ("stylus_friction_n", v.stylus_friction_n, dev.continuous_force_n),
        )
        for key, value, limit in checks:
            if value > limit:
                raise ValueError(
                    f"rendering.{key} = {value!r} exceeds the {dev.name} limit "
                    f"(allowed: <= {limit})"
                )
        return v

    @model_validator(mode="after")
    def _consistent(self) -> ControllerConfig:
        if sorted(self.parameter_sets) != list(range(1, 9)):
            raise ValueError(
                f"parameter_sets: keys {sorted(self.parameter_sets)} must be exactly 1..8"
            )
        for name, task in self.tasks.items():
            if task.parameter_set not in self.parameter_sets:
                raise ValueError(f"tasks.{name}.parameter_set = {task.parameter_set}: no such set")
        return self

    # ---- conversion to the controller's types ---------------------------------------

    def boundary_set(self, number: int) -> BoundaryParams:
        """Paper's parameter set ``number`` (1..8) as :class:`BoundaryParams`."""
        if number not in self.parameter_sets:
            raise KeyError(f"parameter set {number!r}: have {sorted(self.parameter_sets)}")
        return self.parameter_sets[number].params()

    def task_boundary(self, task: str) -> BoundaryParams:
        return self.boundary_set(self._task(task).parameter_set)

    def _task(self, task: str) -> TaskPreset:
        if task not in self.tasks:
            raise KeyError(f"task {task!r}: have {sorted(self.tasks)}")
        return self.tasks[task]

    def assist_settings(
        self,
        task: str,
        *,
        bottom_radius_m: float | None = None,
        height_m: float | None = None,
        wall_angle_deg: float | None = None,
        threshold: float | None = None,
        max_adjust_bottom_radius_m: float | None = None,
        max_adjust_height_m: float | None = None,
        max_adjust_wall_angle_deg: float | None = None,
        sigma: float | tuple[float, float, float] | list[float] | None = None,
        d: tuple[float, float, float] | list[float] | None = None,
        boundary_stiffness_n_per_m: float | None = None,
        boundary_damping_n_s_per_m: float | None = None,
        guidance_force_cap_n: float | None = None,
        approach_axis_world: tuple[float, float, float] | None = None,
        T_world_camera: Any = None,
        **ignored: Any,
    ) -> AssistSettings:
        """:class:`AssistSettings` for ``task`` with optional live overrides.

        The keyword names match :class:`app.runtime.api.TunableParams`, so the runtime can
        pass ``**params.model_dump(exclude={"task", "mode", "intent_adjusted"})``.
        Unknown keywords are refused. Overrides above the device limits are refused: the
        same limits as at load (the guidance cap at most the continuous rating).
        ``T_world_camera``: the pose of the camera the operator watches (4x4), for the
        camera-aligned workspace mapping (see :class:`Workspace`).
        """
        if ignored:
            raise TypeError(f"assist_settings: unknown overrides {sorted(ignored)}")
        preset = self._task(task)
        base = self.task_boundary(task)
        initial = BoundaryParams(
            bottom_radius_m=base.bottom_radius_m if bottom_radius_m is None else bottom_radius_m,
            height_m=base.height_m if height_m is None else height_m,
            wall_angle_deg=base.wall_angle_deg if wall_angle_deg is None else wall_angle_deg,
        )
        ma = self.max_adjust
        sig = self.sigma if sigma is None else sigma
        if isinstance(sig, int | float):
            sig = (float(sig),) * 3
        dev = self.device
        ren = self.rendering
        k = ren.boundary_stiffness_n_per_m if boundary_stiffness_n_per_m is None else (
            boundary_stiffness_n_per_m)  # fmt: skip
        b = ren.boundary_damping_n_s_per_m if boundary_damping_n_s_per_m is None else (
            boundary_damping_n_s_per_m)  # fmt: skip
        gcap = ren.guidance_force_cap_n if guidance_force_cap_n is None else guidance_force_cap_n
        for key, value, limit in (
            ("boundary_stiffness_n_per_m", k, dev.max_stiffness_n_per_m),
            ("boundary_damping_n_s_per_m", b, dev.max_damping_n_s_per_m),
            ("guidance_force_cap_n", gcap, dev.continuous_force_n),
        ):
            if value > limit:
                raise ValueError(f"{key} = {value!r} exceeds the {dev.name} limit (<= {limit})")
        rl = self.rate_limits
        rg = self.ranges
        return AssistSettings(
            initial_boundary=initial,
            threshold=self.threshold if threshold is None else threshold,
            max_adjust=BoundaryAdjust(
                bottom_radius_m=ma.bottom_radius_m
                if max_adjust_bottom_radius_m is None
                else max_adjust_bottom_radius_m,
                height_m=ma.height_m if max_adjust_height_m is None else max_adjust_height_m,
                wall_angle_deg=ma.wall_angle_deg
                if max_adjust_wall_angle_deg is None
                else max_adjust_wall_angle_deg,
            ),
            ranges=BoundaryRanges(
                bottom_radius_m=tuple(rg.bottom_radius_m),
                height_m=tuple(rg.height_m),
                wall_angle_deg=tuple(rg.wall_angle_deg),
            ),
            sigma=tuple(float(x) for x in sig),
            d=tuple(float(x) for x in (self.d if d is None else d)),
            guidance_force_cap_n=gcap,
            boundary_stiffness_n_per_m=k,
            boundary_damping_n_s_per_m=b,
            force_cap_n=min(ren.force_cap_n, dev.peak_force_n),
            force_limits=ForceLimitSettings(
                peak_force_n=dev.peak_force_n,
                continuous_force_n=dev.continuous_force_n,
                continuous_window_s=dev.continuous_window_s,
                friction_n=ren.stylus_friction_n,
                friction_velocity_m_s=ren.friction_velocity_m_s,
            ),
            rates=BoundaryRates(
                bottom_radius_m_per_s=rl.bottom_radius_m_per_s,
                height_m_per_s=rl.height_m_per_s,
                wall_angle_deg_per_s=rl.wall_angle_deg_per_s,
            ),
            guidance_gain_rate_per_s=rl.guidance_gain_per_s,
            target_rate_m_per_s=rl.target_m_per_s,
            new_target_distance_m=rl.new_target_distance_m,
            proxy_max_speed_m_per_s=rl.proxy_max_speed_m_per_s,
            force_rate_n_per_s=rl.force_n_per_s,
            release_time_s=rl.release_time_s,
            approach_axis_world=tuple(
                preset.approach_axis_world if approach_axis_world is None else approach_axis_world
            ),
            target_offset_m=preset.target_offset_m,
            target_offset_direction=preset.target_offset_direction,
            workspace=self.workspace.mapping(T_world_camera),
        )


def default_controller_config() -> ControllerConfig:
    """The embedded defaults (no file)."""
    return ControllerConfig()
