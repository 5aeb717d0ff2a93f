"""The assist step's types: its settings (:class:`AssistSettings`), one tick's input and
output (:class:`AssistInput`, :class:`AssistOutput`) and the assist target rule
(:func:`assist_target`). :mod:`app.controller.assist` holds the step itself and exports
these names too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from app.controller.adjust import (
    PAPER_MAX_ADJUST,
    PAPER_RANGES,
    PAPER_RATES,
    BoundaryAdjust,
    BoundaryRanges,
    BoundaryRates,
)
from app.controller.boundary import BoundaryParams, unit_axis
from app.controller.force_limits import ForceLimitSettings
from app.controller.workspace import WorkspaceMapping

Vec3 = tuple[float, float, float]
Mode = Literal["none", "guidance", "boundary"]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
MODES = ("none", "guidance", "boundary")

# Grasping preset (paper's set 5): theta 60 deg, H 5 cm, S 3 cm.
_GRASPING = BoundaryParams(bottom_radius_m=0.03, height_m=0.05, wall_angle_deg=60.0)


def _pos(name: str, v: float, *, allow_zero: bool = False) -> None:
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        raise ValueError(f"AssistSettings.{name} = {v!r}: must be {'>=' if allow_zero else '>'} 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class AssistSettings:
    """Everything tunable in the assist step. Built by the runtime from the controller
    config and the live :class:`~app.runtime.api.TunableParams` (see
    :meth:`app.config.controller.ControllerConfig.assist_settings`).

    Stiffness and damping are device-frame values (what the hand feels, N/m and N s/m
    of stylus motion); forces are in N; ``sigma`` and ``d`` are per device axis
    (x, y, z) of the normalized workspace; ``approach_axis_world`` need not be unit.
    ``target_offset_m`` is for the caller (see :func:`assist_target`); ``step`` takes
    the target with the offset already applied.
    """

    initial_boundary: BoundaryParams = _GRASPING
    threshold: float = 0.6
    max_adjust: BoundaryAdjust = PAPER_MAX_ADJUST
    ranges: BoundaryRanges = PAPER_RANGES
    sigma: Vec3 = (0.4, 0.4, 0.4)
    d: Vec3 = (0.3, 0.3, 1.0)
    guidance_force_cap_n: float = 0.5
    boundary_stiffness_n_per_m: float = 300.0
    boundary_damping_n_s_per_m: float = 1.0
    force_cap_n: float = 3.3
    # the device's peak and continuous limits and the stylus friction (applied to the
    # total force; the effective peak is the smaller of force_cap_n and its peak)
    force_limits: ForceLimitSettings = field(default_factory=ForceLimitSettings)
    rates: BoundaryRates = PAPER_RATES
    guidance_gain_rate_per_s: float = 2.0
    target_rate_m_per_s: float = 0.1
    new_target_distance_m: float = 0.03
    proxy_max_speed_m_per_s: float = 1.0
    force_rate_n_per_s: float = 500.0
    release_time_s: float = 0.05
    approach_axis_world: Vec3 = (0.0, 0.0, 1.0)
    target_offset_m: float = 0.0
    target_offset_direction: Literal["approach_axis", "view_ray"] = "approach_axis"
    workspace: WorkspaceMapping = field(default_factory=WorkspaceMapping)

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"AssistSettings.threshold = {self.threshold!r}: must be in (0, 1)")
        if len(self.sigma) != 3 or any(not (math.isfinite(s) and s > 0) for s in self.sigma):
            raise ValueError(f"AssistSettings.sigma = {self.sigma!r}: need 3 values > 0")
        if len(self.d) != 3 or any(not (0.0 <= v <= 1.0) for v in self.d):
            raise ValueError(f"AssistSettings.d = {self.d!r}: need 3 values in [0, 1]")
        for name in (
            "guidance_force_cap_n",
            "boundary_stiffness_n_per_m",
            "boundary_damping_n_s_per_m",
            "target_offset_m",
        ):
            _pos(name, getattr(self, name), allow_zero=True)
        for name in (
            "force_cap_n",
            "guidance_gain_rate_per_s",
            "target_rate_m_per_s",
            "new_target_distance_m",
            "proxy_max_speed_m_per_s",
            "force_rate_n_per_s",
            "release_time_s",
        ):
            _pos(name, getattr(self, name))
        unit_axis(self.approach_axis_world)
        if self.target_offset_direction not in ("approach_axis", "view_ray"):
            raise ValueError(
                f"AssistSettings.target_offset_direction = {self.target_offset_direction!r}: "
                "must be 'approach_axis' or 'view_ray'"
            )


def assist_target(
    gazed_world_m: Vec3, settings: AssistSettings, *, camera_world_m: Vec3 | None = None
) -> Vec3:
    """The assist target (world, m): the gazed surface point moved ``target_offset_m``
    deeper (grasping: about the ball's radius; cutting: none).

    With ``target_offset_direction == "view_ray"`` and the camera's position
    ``camera_world_m`` (world, m; the translation of ``T_world_camera``) the offset goes
    along the ray from the camera through the gazed point: the camera sees the ball's
    near side, whose centre lies one radius further along that ray. Otherwise (or with no
    camera position, or a camera at the gazed point) it goes down the approach axis, as
    SPEC 4 words it.
    """
    gx, gy, gz = float(gazed_world_m[0]), float(gazed_world_m[1]), float(gazed_world_m[2])
    o = settings.target_offset_m
    if settings.target_offset_direction == "view_ray" and camera_world_m is not None:
        dx = gx - float(camera_world_m[0])
        dy = gy - float(camera_world_m[1])
        dz = gz - float(camera_world_m[2])
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        if math.isfinite(n) and n > 1e-9:
            return (gx + o * dx / n, gy + o * dy / n, gz + o * dz / n)
    ax, ay, az = unit_axis(settings.approach_axis_world)
    return (gx - o * ax, gy - o * ay, gz - o * az)


@dataclass(frozen=True, slots=True)
class AssistInput:
    """One tick's inputs. Stylus in the device frame (m, m/s); target in the world
    frame (m), offset already applied, or None; ``confidence`` is ci in [0, 1]."""

    stylus_pos_device_m: Vec3
    stylus_vel_device_m_s: Vec3
    target_world_m: Vec3 | None
    confidence: float
    mode: Mode
    intent_adjusted: bool
    dt_s: float


@dataclass(frozen=True, slots=True)
class AssistOutput:
    """One tick's outputs. ``force_device_n`` is what to render (device frame, N);
    ``robot_target_world_m`` where the arm goes (world, m); the component forces are in
    world axes (N) before the total cap and rate limit; ``boundary_set`` is what the
    confidence asks for, ``boundary_rendered`` what is rendered (rate-limited; H = 0 when
    the boundary is off); ``penetration_m`` the tool's distance to the proxy (world m);
    ``average_force_n`` the moving average of the rendered force's magnitude (N), the
    one the device's continuous rating limits."""

    force_device_n: Vec3
    robot_target_world_m: Vec3
    stylus_world_m: Vec3
    proxy_world_m: Vec3
    guidance_force_world_n: Vec3
    boundary_force_world_n: Vec3
    boundary_set: BoundaryParams
    boundary_rendered: BoundaryParams
    scaled_confidence: float
    guidance_gain: float
    penetration_m: float
    target_rendered_world_m: Vec3 | None = None
    average_force_n: float = 0.0


def safe_output(
    settings: AssistSettings,
    hold_world_m: Vec3,
    stylus_pos_device_m: Vec3 | None = None,
) -> AssistOutput:
    """Zero force; the robot holds at ``hold_world_m`` (clamped to the workspace); no
    aid; boundary shown off. What the runtime renders on any fault."""
    ws = settings.workspace
    hold = ws.clamp_world(hold_world_m)
    stylus_w = ws.device_to_world(stylus_pos_device_m) if stylus_pos_device_m else hold
    ib = settings.initial_boundary
    off = BoundaryParams(
        bottom_radius_m=ib.bottom_radius_m, height_m=0.0, wall_angle_deg=ib.wall_angle_deg
    )
    return AssistOutput(ZERO3, hold, stylus_w, hold, ZERO3, ZERO3, ib, off, -1.0, 0.0, 0.0, None)
