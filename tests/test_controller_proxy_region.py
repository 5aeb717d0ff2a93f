"""The proxy and the robot command stay in the region allowed by the *rendered* boundary
on every tick, and the command moves at bounded speed, under random tool paths and random
confidence and target jumps (SPEC 6: "always allowed and moves continuously")."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from app.config.controller import ControllerConfig
from app.controller.adjust import BoundaryRateLimiter
from app.controller.assist import AssistController, AssistInput
from app.controller.boundary import (
    BoundaryParams,
    ProxyRenderer,
    penetration_depth,
    region_step_bound_m,
    unit_axis,
)

CFG = ControllerConfig()
DT = 1e-3


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["cutting", "grasping"]))
def test_proxy_and_command_allowed_every_tick_under_random_jumps(seed, task):
    _random_session(seed, task)


def test_random_sessions_really_engage_and_touch_the_boundary():
    """The property above is not vacuous: its sessions raise the boundary and press on it."""
    engaged = contact = 0
    for seed in range(4):
        for task in ("cutting", "grasping"):
            e, c = _random_session(seed, task)
            engaged += e
            contact += c
    assert engaged > 1000 and contact > 100, (engaged, contact)


def _random_session(seed: int, task: str) -> tuple[int, int]:
    """Checks every tick; returns (ticks with the boundary up, ticks in contact)."""
    rng = np.random.default_rng(seed)
    s = CFG.assist_settings(task)
    ws = s.workspace
    axis = unit_axis(s.approach_axis_world)
    he = np.asarray(ws.device_half_extent_m)
    ctl = AssistController(s)
    pos = np.asarray(ws.world_to_device((0.45, 0.0, 0.15)))
    ctl.reset(tuple(pos))
    vel = np.zeros(3)
    target = tuple(np.asarray(ws.device_to_world(pos)) + rng.uniform(-0.05, 0.05, 3))
    ci = float(rng.uniform())
    mode = "boundary"
    prev = None
    prev_cmd = np.asarray(ctl.command_world_m)
    prev_f = np.zeros(3)
    engaged_ticks = contact_ticks = 0
    vmax = s.proxy_max_speed_m_per_s
    for _ in range(1500):
        u = rng.random()
        if u < 0.004:  # a new target near the stylus, or none
            near = np.asarray(ws.device_to_world(pos)) + rng.uniform(-0.08, 0.08, 3)
            target = None if rng.random() < 0.15 else tuple(near)
        elif u < 0.02 and target is not None:  # small moves: the rendered target follows
            target = tuple(np.asarray(target) + rng.uniform(-0.01, 0.01, 3))
        if rng.random() < 0.005:
            ci = float(rng.choice([0.0, 1.0, rng.uniform()]))
        if rng.random() < 0.001:
            mode = str(rng.choice(["none", "guidance", "boundary"]))
        # a hand: up to 0.25 m/s in the device (1 m/s world), often pushing into walls
        vel = 0.97 * vel + rng.normal(0.0, 0.01, 3)
        n = np.linalg.norm(vel)
        if n > 0.25:
            vel *= 0.25 / n
        pos = np.clip(pos + vel * DT, -0.95 * he, 0.95 * he)
        out = ctl.step(AssistInput(tuple(pos), tuple(vel), target, ci, mode, True, DT))
        cmd = np.asarray(ctl.command_world_m)
        rb = out.boundary_rendered
        tr = out.target_rendered_world_m
        if rb.height_m > 0.0:
            engaged_ticks += 1
            contact_ticks += out.penetration_m > 1e-6
            assert penetration_depth(out.proxy_world_m, tr, rb, axis) <= 1e-9
            assert penetration_depth(cmd, tr, rb, axis) <= 1e-9
        region = 0.0
        if prev is not None and prev[0].height_m > 0.0 and rb.height_m > 0.0:
            moved = math.dist(prev[1], tr)
            if moved <= s.new_target_distance_m:
                region = region_step_bound_m(prev[0], rb, target_moved_m=moved)
        assert np.linalg.norm(cmd - prev_cmd) <= region + 2.0 * vmax * DT + 1e-9
        f = np.asarray(out.force_device_n)
        assert np.linalg.norm(f - prev_f) <= s.force_rate_n_per_s * DT + 1e-12
        prev = (rb, tr)
        prev_cmd, prev_f = cmd, f
    return engaged_ticks, contact_ticks


params_st = st.builds(
    BoundaryParams,
    bottom_radius_m=st.floats(0.01, 0.07),
    height_m=st.floats(0.0, 0.15),
    wall_angle_deg=st.floats(5.0, 85.0),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(params_st, min_size=2, max_size=6), st.integers(0, 2**31 - 1))
def test_renderer_under_rate_limited_parameter_jumps(sets, seed):
    """ProxyRenderer alone: set parameters jump at random, the rendered ones follow at the
    paper's rates (one already up, H > 0), the tool wanders at up to 1 m/s: the proxy and
    the command are allowed every tick; the proxy's step is at most the region's step plus
    the way to the tool, the command's at most the region's step plus 2 v dt."""
    rng = np.random.default_rng(seed)
    lim = BoundaryRateLimiter()
    first = sets[0]
    lim.reset(BoundaryParams(bottom_radius_m=first.bottom_radius_m, height_m=max(
        first.height_m, 0.01), wall_angle_deg=first.wall_angle_deg))  # fmt: skip
    t0 = (0.0, 0.0, 0.0)
    tool = np.array([0.0, 0.0, lim.height_m + 0.02])
    pr = ProxyRenderer(start_world_m=tool)
    old = lim.rendered
    prev, prev_cmd = tool.copy(), tool.copy()
    vel = np.zeros(3)
    for i in range(1200):
        want = sets[min(i // 200, len(sets) - 1)]
        lim.step_raw(want.bottom_radius_m, max(want.height_m, 0.005), want.wall_angle_deg, DT)
        bp = lim.rendered
        vel = 0.9 * vel + rng.normal(0.0, 0.3, 3)
        n = np.linalg.norm(vel)
        if n > 1.0:
            vel /= n
        prev_tool = tool
        tool = np.clip(tool + vel * DT, -0.2, 0.2)
        p = np.asarray(pr.update(tool, t0, bp, dt_s=DT))
        cmd = np.asarray(pr.command_world_m)
        assert penetration_depth(p, t0, bp) <= 1e-9
        assert penetration_depth(cmd, t0, bp) <= 1e-9
        region = region_step_bound_m(old, bp)
        reach = np.linalg.norm(prev - prev_tool) + np.linalg.norm(tool - prev_tool)
        assert np.linalg.norm(p - prev) <= region + reach + 1e-9
        assert np.linalg.norm(cmd - prev_cmd) <= region + 2 * pr.max_speed_m_per_s * DT + 1e-9
        prev, prev_cmd, old = p, cmd, bp
