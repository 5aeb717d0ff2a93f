"""Headless simulated trials (SIMULATION), built from the system config: the simulated
device set driven by the real runtime core (assist controller, gaze pipeline, intent
tracker, robot commands) on the simulated clock, as fast as the CPU allows (no pacing,
no threads). Same config and seed, same result (wall time aside).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from app.controller.boundary import BoundaryParams, penetration_depth
from app.runtime.api import MarkOutcome, StartTrial, StopTrial
from app.sim.trial import ASSIST_MODES, SETTLE_S, TrialResult
from app.system.build import build_core, build_devices, initial_params
from app.system.config import SystemConfig


def run_trial(
    cfg: SystemConfig,
    *,
    task: str,
    assist: str,
    intent_adjusted: bool = True,
    seed: int = 0,
    participant: int | None = None,
    intent_model: Any = None,
    max_sim_s: float | None = None,
    stop_after_attempts: int | None = None,
    recorder: Any = None,
) -> TrialResult:
    """Run one whole simulated trial of ``task`` with ``assist`` (none, guidance,
    boundary) and return its result. ``seed`` lays out the scene and draws the noise;
    ``participant`` (default ``sim.participant``, else the seed) picks the simulated
    person. Every device must be the simulation's (``devices.*.type: sim``).
    ``recorder``: the core's RecordSink (e.g. a ThreadRecorder's ``sink``), or None."""
    if assist not in ASSIST_MODES:
        raise ValueError(f"assist {assist!r}: expected one of {', '.join(ASSIST_MODES)}")
    if not cfg.devices.all_sim:
        raise ValueError(
            f"a headless trial needs every device simulated, got {cfg.devices.types()}"
        )
    if participant is not None:
        cfg = cfg.model_copy(
            update={"sim": cfg.sim.model_copy(update={"participant": int(participant)})}
        )
    params = initial_params(cfg, task=task, mode=assist, intent_adjusted=intent_adjusted)
    wall0 = time.perf_counter()
    devices = build_devices(cfg, task=task, seed=seed)
    world = devices.sim.world
    monitor = devices.sim.trial_monitor
    core = build_core(devices, cfg, params=params, intent_model=intent_model, recorder=recorder)
    limit = max_sim_s if max_sim_s is not None else cfg.sim.detectors.timeout_s + 1.0
    core.submit(StartTrial(who="sim", seed=None))
    obs = _Observer(
        world,
        core,
        boundary=(assist == "boundary"),
        new_target_distance_m=cfg.controller.rate_limits.new_target_distance_m,
    )
    op = world.operator
    try:
        while world.t_s < limit:
            core.tick(world.t_s)
            obs.tick(world.t_s)
            if monitor.success is not None:
                break
            if stop_after_attempts is not None and op.attempts >= stop_after_attempts:
                break
        end_t_s = world.t_s
        if recorder is not None and core.snapshot().trial_state in ("running", "paused"):
            # ended here, not by the monitor: the core closes the trial (one more tick,
            # after the end) so that its recording closes cleanly: complete, in Parquet
            if monitor.success is None and world.t_s >= limit:
                core.submit(MarkOutcome(success=False, reason="timeout", who="sim"))
            else:
                core.submit(StopTrial(who="sim"))
            core.tick(world.t_s)
    finally:
        for dev in devices.all():
            dev.close()
    wall = time.perf_counter() - wall0
    success = bool(monitor.success)
    reason = monitor.failure_reason if monitor.success is not None else "timeout"
    decided = monitor.decided_t_s if monitor.decided_t_s is not None else end_t_s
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
        sim_time_s=round(end_t_s, 6),
        wall_time_s=round(wall, 3),
        retargets=obs.retargets,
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

    def __init__(self, world, core, *, boundary: bool, new_target_distance_m: float) -> None:
        self.world, self.core, self.boundary = world, core, boundary
        self.new_target_distance_m = new_target_distance_m
        self.retargets = 0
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
            # small moves (the target following the fixation) keep the boundary up; a
            # jump beyond new_target_distance_m restarts its H at 0 and its settling
            prev = self._target
            jump = prev is None or tgt is None or math.dist(prev, tgt) > self.new_target_distance_m
            if jump:
                self._target_t = t_s
                if prev is not None and tgt is not None:
                    self.retargets += 1
            self._target = tgt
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
            tool_pen, proxy_pen, cmd_pen = _penetrations(core.last_assist_result, world, tgt)
            self.max_tool_pen = max(self.max_tool_pen, tool_pen)
            self.max_proxy_pen = max(self.max_proxy_pen, proxy_pen)
            self.max_cmd_pen = max(self.max_cmd_pen, cmd_pen)
            self.max_tool_beyond_proxy = max(self.max_tool_beyond_proxy, tool_pen - proxy_pen)
            self.max_tool_beyond_cmd = max(self.max_tool_beyond_cmd, tool_pen - cmd_pen)


def _penetrations(r, world, tgt) -> tuple[float, float, float]:
    """How deep the simulated tool, the controller's proxy and the robot command the arm
    holds are in the rendered forbidden region (m), from the core's latest assist result
    ``r`` (the boundary the operator feels)."""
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
