"""Headless simulated trials (simulation): the simulated device set driven by the real
runtime core (``app.runtime.core.Core``: assist controller, gaze pipeline, intent
tracker, robot commands), with a simulated clock, as fast as the CPU allows (no pacing,
no threads). Same seed, same result (wall time aside).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from app.runtime.api import StartTrial, TunableParams
from app.sim.config import SimConfig
from app.sim.devices import make_sim_devices

ASSIST_MODES = ("none", "guidance", "boundary")
JSON_KEYS = (
    "task",
    "assist",
    "intent_adjusted",
    "seed",
    "success",
    "failure_reason",
    "time_s",
    "attempts",
    "sim_time_s",
    "wall_time_s",
)
SETTLE_S = 2.0  # the boundary's H ramps up at 5 cm/s after a new target


@dataclass(frozen=True)
class TrialResult:
    """One trial's outcome. ``time_s``: simulated s from the start of the reach to
    success or failure; ``sim_time_s``: all simulated time; ``wall_time_s``: wall clock.
    ``intent_adjusted`` is whether the intent adjusted the assistance: always False with
    assist ``"none"`` (no aid to adjust), whatever was asked for."""

    task: str
    assist: str
    intent_adjusted: bool
    seed: int
    success: bool
    failure_reason: str | None
    time_s: float
    attempts: int
    sim_time_s: float
    wall_time_s: float
    # not in the CLI's JSON: mechanism observables for tests and studies.
    # depth_errors_*: tool minus target along the camera's optical axis at each close
    # (m), against the true target and against the assist target the core had then.
    depth_errors_at_close_m: tuple[float, ...] = field(default=(), repr=False)
    assist_depth_errors_at_close_m: tuple[float, ...] = field(default=(), repr=False)
    # deepest the tool / the controller's proxy / the robot command the arm was going to
    # went into the rendered forbidden region once the boundary had settled on its target
    # (target unchanged for SETTLE_S), the most the tool was deeper than the proxy and
    # than its command (the arm's own tracking), in metres. The command is sent at the
    # runtime's robot rate (20 Hz) and held in between, so a region moving onto it can
    # take it in before the next one.
    max_tool_penetration_m: float = field(default=0.0, repr=False)
    max_proxy_penetration_m: float = field(default=0.0, repr=False)
    max_command_penetration_m: float = field(default=0.0, repr=False)
    max_tool_beyond_proxy_m: float = field(default=0.0, repr=False)
    max_tool_beyond_command_m: float = field(default=0.0, repr=False)
    boundary_settled_s: float = field(default=0.0, repr=False)

    def to_json_dict(self) -> dict[str, Any]:
        """Exactly the CLI's JSON keys (issue 4)."""
        return {k: getattr(self, k) for k in JSON_KEYS}


def task_params(
    task: str, assist: str, intent_adjusted: bool, controller_config=None
) -> TunableParams:
    """Live parameters for a trial: the task's boundary preset (paper: cutting set 2,
    grasping set 5), the assistance mode, intent adjustment on/off."""
    from app.runtime.sim_setup import task_params as preset_params

    if assist not in ASSIST_MODES:
        raise ValueError(f"assist {assist!r}: expected one of {', '.join(ASSIST_MODES)}")
    return preset_params(
        task, controller_config=controller_config, mode=assist, intent_adjusted=intent_adjusted
    )


def sim_gaze_config(sim_config: SimConfig):
    """The gaze pipeline config of headless simulated trials: the defaults with the
    trial's target filters (``SimConfig.trial_gaze_filters``) and the sim's video pane."""
    from app.gaze.config import GazeConfig

    f = sim_config.trial_gaze_filters
    s = sim_config.screen
    target: dict[str, Any] = {"ee_exclusion_radius_px": f.ee_exclusion_radius_px}
    if f.object_min_height_m is not None:
        target.update(support_z_m=0.0, min_height_m=f.object_min_height_m)
    return GazeConfig.model_validate(
        {
            "target": target,
            "video_pane": {
                "x_px": s.pane_x_px,
                "y_px": s.pane_y_px,
                "width_px": s.pane_width_px,
                "height_px": s.pane_height_px,
            },
        }
    )


def build_sim_core(
    devices,
    *,
    params: TunableParams,
    sim_config: SimConfig | None = None,
    intent_model: Any = None,
    controller_config: Any = None,
    gaze_config: Any = None,
    runtime_config: Any = None,
    recorder: Any = None,
):
    """The runtime core over simulated devices, built one way for headless trials and
    the demo: the simulation's own (synthetic) intent model, the trial gaze filters of
    ``sim_config`` (default: the world's), and the simulated operator taught the
    device-to-world mapping the controller really uses."""
    from app.runtime.core import Core
    from app.sim.intent_fit import sim_intent_model_for

    world = devices.extras["world"]
    sim_config = sim_config if sim_config is not None else world.cfg
    core = Core(
        devices,
        controller_config=controller_config,
        gaze_config=gaze_config if gaze_config is not None else sim_gaze_config(sim_config),
        runtime_config=runtime_config,
        intent_model=(
            intent_model if intent_model is not None else sim_intent_model_for(sim_config.eye)
        ),
        params=params,
        recorder=recorder,
        intent_model_synthetic=True,
    )
    world.set_device_to_world(core.assist.device_to_world)
    return core


def run_trial(
    *,
    task: str,
    assist: str,
    intent_adjusted: bool = True,
    seed: int = 0,
    sim_config: SimConfig | None = None,
    controller_config: Any = None,
    gaze_config: Any = None,
    runtime_config: Any = None,
    intent_model: Any = None,
    max_sim_s: float | None = None,
    stop_after_attempts: int | None = None,
) -> TrialResult:
    """Run one whole simulated trial and return its result (see module docstring)."""
    sim_config = sim_config or SimConfig()
    params = task_params(task, assist, intent_adjusted, controller_config)
    wall0 = time.perf_counter()
    devices = make_sim_devices(task, seed, sim_config)
    world = devices.extras["world"]
    monitor = devices.extras["trial_monitor"]
    core = build_sim_core(
        devices,
        params=params,
        sim_config=sim_config,
        intent_model=intent_model,
        controller_config=controller_config,
        gaze_config=gaze_config,
        runtime_config=runtime_config,
    )
    limit = max_sim_s if max_sim_s is not None else sim_config.detectors.timeout_s + 1.0
    core.submit(StartTrial(who="sim", seed=None))
    obs = _Observer(world, core, boundary=(assist == "boundary"))
    op = world.operator
    try:
        while world.t_s < limit:
            core.tick(world.t_s)
            obs.tick(world.t_s)
            if monitor.success is not None:
                break
            if stop_after_attempts is not None and op.attempts >= stop_after_attempts:
                break
    finally:
        for dev in devices.all():
            dev.close()
    wall = time.perf_counter() - wall0
    success = bool(monitor.success)
    reason = monitor.failure_reason if monitor.success is not None else "timeout"
    decided = monitor.decided_t_s if monitor.decided_t_s is not None else world.t_s
    return TrialResult(
        task=task,
        assist=assist,
        # without assistance there is nothing for the intent to adjust: report false
        intent_adjusted=bool(intent_adjusted) and assist != "none",
        seed=int(seed),
        success=success,
        failure_reason=None if success else reason,
        time_s=round(max(0.0, decided - monitor.reach_started_t_s), 6),
        attempts=int(monitor.attempts),
        sim_time_s=round(world.t_s, 6),
        wall_time_s=round(wall, 3),
        depth_errors_at_close_m=tuple(op.depth_errors_at_close_m),
        assist_depth_errors_at_close_m=tuple(obs.assist_depth_errors),
        max_tool_penetration_m=obs.max_tool_pen,
        max_proxy_penetration_m=obs.max_proxy_pen,
        max_command_penetration_m=obs.max_cmd_pen,
        max_tool_beyond_proxy_m=obs.max_tool_beyond_proxy,
        max_tool_beyond_command_m=obs.max_tool_beyond_cmd,
        boundary_settled_s=obs.settled_s,
    )


class _Observer:
    """Mechanism observables of a running trial, read from the core's latest state
    (every 10th tick; at every close of the operator)."""

    def __init__(self, world, core, *, boundary: bool) -> None:
        import numpy as np

        self.world, self.core, self.boundary = world, core, boundary
        self.cam_axis = np.asarray(world.camera.T_world_camera[:3, 2], float)
        self.assist_depth_errors: list[float] = []
        self.max_tool_pen = 0.0
        self.max_proxy_pen = 0.0
        self.max_tool_beyond_proxy = 0.0
        self.max_cmd_pen = 0.0
        self.max_tool_beyond_cmd = 0.0
        self.settled_s = 0.0
        self._attempts = 0
        self._target = None
        self._target_t = 0.0
        self._n = 0

    def tick(self, t_s: float) -> None:
        core, world = self.core, self.world
        tgt = core.target_world_m
        if tgt != self._target:
            self._target, self._target_t = tgt, t_s
        op = world.operator
        if op.attempts != self._attempts:
            self._attempts = op.attempts
            if tgt is not None:
                tool = world.tool_world_m()
                e = [tool[i] - tgt[i] for i in range(3)]
                self.assist_depth_errors.append(
                    float(sum(e[i] * self.cam_axis[i] for i in range(3)))
                )
        self._n += 1
        if (
            self.boundary
            and self._n % 10 == 0
            and tgt is not None
            and t_s - self._target_t >= SETTLE_S
        ):
            self.settled_s += 10 * core.config.haptic_rate_hz**-1
            tool_pen, proxy_pen, cmd_pen = _penetrations(core, world, tgt)
            self.max_tool_pen = max(self.max_tool_pen, tool_pen)
            self.max_proxy_pen = max(self.max_proxy_pen, proxy_pen)
            self.max_cmd_pen = max(self.max_cmd_pen, cmd_pen)
            self.max_tool_beyond_proxy = max(self.max_tool_beyond_proxy, tool_pen - proxy_pen)
            self.max_tool_beyond_cmd = max(self.max_tool_beyond_cmd, tool_pen - cmd_pen)


def _penetrations(core, world, tgt) -> tuple[float, float, float]:
    """How deep the simulated tool, the controller's proxy and the robot command the arm
    holds are in the rendered forbidden region (m), from the core's latest result (the
    boundary the operator feels)."""
    from app.controller.boundary import BoundaryParams, penetration_depth

    r = core.last_assist_result
    if r is None:
        return 0.0, 0.0, 0.0
    s, h, th = r.boundary_rendered
    if h <= 0.0:
        return 0.0, 0.0, 0.0
    bp = BoundaryParams(bottom_radius_m=s, height_m=h, wall_angle_deg=th)
    ax = r.approach_axis_world
    return (
        float(penetration_depth(world.tool_world_m(), tgt, bp, ax)),
        float(penetration_depth(r.proxy_world_m, tgt, bp, ax)),
        float(penetration_depth(world.commanded_tool_world_m, tgt, bp, ax)),
    )
