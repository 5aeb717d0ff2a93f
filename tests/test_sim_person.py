"""The simulation under the real runtime core (a few simulated seconds each): a person at
a browser as the operator (SetOperator / OperatorInput), and StartTrial(seed) /
ResetTrial re-seeding the world, resetting its trial monitor, reporting the scene seed."""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.runtime.api import OperatorInput, ResetTrial, SetOperator, StartTrial  # noqa: E402
from app.sim.config import SimConfig  # noqa: E402
from app.system.build import build_sim_devices  # noqa: E402

DT = 0.001
BROWSER_PERIOD_S = 1.0 / 60.0  # a browser sends mouse/keyboard input at ~60 Hz


def _core(task="grasping", seed=1, assist="boundary"):
    from app.system.build import build_core, initial_params
    from app.system.config import SystemConfig

    cfg = SystemConfig(sim=SimConfig())
    devices = build_sim_devices(task, seed, cfg.sim)
    core = build_core(devices, cfg, params=initial_params(cfg, task=task, mode=assist))
    world = devices.sim.world
    return devices, world, core


def _run(core, world, seconds, *, each_browser_period=None):
    n = int(round(seconds / DT))
    next_in = world.t_s
    for _ in range(n):
        if each_browser_period is not None and world.t_s >= next_in - 1e-9:
            each_browser_period()
            next_in += BROWSER_PERIOD_S
        core.tick(world.t_s)


def _ball_px(world):
    u, v, _ = world.camera.project(world.layout.ball_center_world_m)
    return u, v


def test_mouse_on_the_ball_in_person_mode_puts_the_target_near_the_ball():
    devices, world, core = _core()
    core.submit(SetOperator("person", who="t"))
    core.submit(StartTrial(who="t"))
    u, v = _ball_px(world)
    eye_next = world.eye.next_sample_t_s
    rng = np.random.default_rng(0)

    def mouse():  # a hand on a mouse: a px or two of tremor
        du, dv = rng.normal(0.0, 1.0, 2)
        core.submit(OperatorInput(gaze_x_px=u + du, gaze_y_px=v + dv))

    _run(core, world, 2.0, each_browser_period=mouse)
    snap = core.snapshot()
    assert snap.extra["operator"] == "person"
    assert snap.gaze_valid and snap.fixating
    # the pipeline maps the screen sample back through the same pane: the mouse's image px
    assert math.dist(snap.gaze_px, (u, v)) < 6.0
    assert snap.target_world_m is not None
    assert math.dist(snap.target_world_m, world.layout.ball_center_world_m) < 0.03
    assert world.eye.next_sample_t_s == eye_next  # the simulated eye paused


def test_mouse_gaze_is_lost_when_stale_or_off_the_image():
    devices, world, core = _core()
    person = devices.sim.operator_input
    person.set_kind("person")
    k = world.camera.intrinsics
    person.apply(OperatorInput(gaze_x_px=100.0, gaze_y_px=200.0))
    for _ in range(300):
        world.step(DT)
    fresh = devices.gaze.read_new()
    assert len(fresh) == pytest.approx(0.3 * world.cfg.eye.rate_hz, abs=1)
    assert all(s.valid for s in fresh)
    x, y = person.pane.image_to_screen(100.0, 200.0)
    assert fresh[-1].x_px == pytest.approx(x) and fresh[-1].y_px == pytest.approx(y)
    for _ in range(400):  # no mouse for 0.7 s: lost after 0.5 s
        world.step(DT)
    late = devices.gaze.read_new()
    assert late[0].valid and not late[-1].valid
    person.apply(OperatorInput(gaze_x_px=k.width_px + 10.0, gaze_y_px=200.0))  # off the image
    for _ in range(100):
        world.step(DT)
    assert not any(s.valid for s in devices.gaze.read_new())


def test_stylus_steps_move_the_tool_and_are_clamped_to_the_workspace():
    devices, world, core = _core(assist="none")
    core.submit(SetOperator("person", who="t"))
    _run(core, world, 0.3)
    tool0 = np.array(world.tool_world_m())
    x0 = devices.haptic.read().pos_device_m
    hand_x = list(world.operator.x)
    # 4 cm to the left (device -x), 10 steps: the start pose lies right of the device's
    # centre with the camera-aligned mapping, so a step to the left stays in its box
    steps = iter([(-0.004, 0.0, 0.0)] * 10)

    def keys():
        d = next(steps, None)
        if d is not None:
            core.submit(OperatorInput(stylus_delta_device_m=d))

    _run(core, world, 0.2, each_browser_period=keys)
    moving = devices.haptic.read()
    assert moving.pos_device_m[0] == pytest.approx(x0[0] - 0.04, abs=1e-9)
    assert moving.vel_device_m_s[0] < -0.05  # velocity from the motion
    _run(core, world, 1.5)
    tool1 = np.array(world.tool_world_m())
    # the tool went where the controller's mapping (scale 4) sends 4 cm of device -x
    x1 = (x0[0] - 0.04, x0[1], x0[2])
    way = np.subtract(core.assist.device_to_world(x1), core.assist.device_to_world(x0))
    assert np.linalg.norm(way) == pytest.approx(0.16, rel=1e-6)
    assert float((tool1 - tool0) @ way) / np.linalg.norm(way) > 0.1
    assert abs(devices.haptic.read().vel_device_m_s[0]) < 1e-3  # at rest again
    assert world.operator.x == hand_x  # the simulated hand paused
    snap = core.snapshot()
    assert len(snap.force_device_n) == 3 and all(math.isfinite(f) for f in snap.force_device_n)
    for _ in range(6):
        core.submit(OperatorInput(stylus_delta_device_m=(0.05, 0.0, 0.0)))
    core.tick(world.t_s)
    he = world.cfg.person.stylus_half_extent_m
    assert devices.haptic.read().pos_device_m[0] == pytest.approx(he[0])


def test_close_presses_are_attempts_and_drive_the_gripper():
    devices, world, core = _core(assist="none")
    core.submit(SetOperator("person", who="t"))
    core.submit(StartTrial(who="t"))
    _run(core, world, 0.1)
    for closed in (True, False, True):
        core.submit(OperatorInput(close=closed))
        _run(core, world, 0.1)
    snap = core.snapshot()
    assert snap.attempts == 2
    assert devices.sim.trial_monitor.attempts == 2
    assert world.gripper_closed_cmd is True  # the robot task passed the button on


def test_person_input_is_ignored_while_the_simulated_operator_operates():
    devices, world, core = _core(assist="none")
    person = devices.sim.operator_input
    before = devices.haptic.read().pos_device_m
    core.submit(OperatorInput(stylus_delta_device_m=(0.02, 0.0, 0.0), close=True))
    core.tick(world.t_s)
    assert person.ignored_inputs == 1 and not person.button
    assert devices.haptic.read().pos_device_m == pytest.approx(before)
    assert core.snapshot().extra["operator"] == "simulated"
    with pytest.raises(ValueError, match="operator kind"):
        person.set_kind("robot")


def test_switching_back_resumes_the_simulated_operator_from_where_things_are():
    devices, world, core = _core(assist="none")
    core.submit(SetOperator("person", who="t"))
    core.submit(StartTrial(who="t"))
    _run(core, world, 0.5)
    for _ in range(5):
        core.submit(OperatorInput(stylus_delta_device_m=(0.0, 0.01, 0.0)))  # 5 cm up
    _run(core, world, 0.5)
    left_at = devices.haptic.read().pos_device_m
    core.submit(SetOperator("simulated", who="t"))
    core.tick(world.t_s)
    assert core.snapshot().extra["operator"] == "simulated"
    # the hand takes the stylus where the person left it (no jump), at rest
    assert devices.haptic.read().pos_device_m == pytest.approx(left_at, abs=1e-6)
    first = devices.gaze.read_new()
    assert len(first) <= 2  # the eye resumes from now: no burst for the paused time
    eye_next = world.eye.next_sample_t_s
    _run(core, world, 6.0)
    assert world.eye.next_sample_t_s > eye_next + 5.0  # sampling again
    assert core.snapshot().gaze_valid
    moved = np.array(devices.haptic.read().pos_device_m) - np.array(left_at)
    assert np.linalg.norm(moved) > 0.01  # the simulated hand reaches again


# ---- StartTrial(seed) / ResetTrial ---------------------------------------------------


def test_start_trial_with_a_seed_rebuilds_the_scene_and_reports_its_seed():
    devices, world, core = _core(seed=1)
    assert core.snapshot().extra["scene_seed"] == 1
    layout1 = world.layout
    core.submit(StartTrial(who="t", seed=7))
    _run(core, world, 0.2)
    snap = core.snapshot()
    assert world.seed == 7 and snap.extra["scene_seed"] == 7
    assert world.layout.target_world_m != layout1.target_world_m  # another layout
    assert snap.trial_state == "running" and snap.trial_number == 1
    # the core's monitor is the new world's: it judges the new layout
    mon = devices.sim.trial_monitor
    assert mon.layout is world.layout and mon.success is None


def test_a_decided_monitor_is_reset_for_the_next_trial_in_the_same_world():
    devices, world, core = _core(seed=1)
    core.submit(StartTrial(who="t"))
    _run(core, world, 0.1)
    world.monitor.decide(world.t_s, False, "timeout")  # force a verdict
    _run(core, world, 0.2)
    assert core.snapshot().trial_state == "failed"
    core.submit(StartTrial(who="t"))  # same world, no seed
    _run(core, world, 0.5)
    snap = core.snapshot()
    assert snap.trial_state == "running" and snap.trial_number == 2
    assert devices.sim.trial_monitor.success is None
    assert snap.extra["scene_seed"] == 1


def test_reset_trial_keeps_the_layout_and_gives_a_fresh_monitor():
    devices, world, core = _core(seed=2)
    core.submit(StartTrial(who="t"))
    _run(core, world, 0.1)
    old_monitor = world.monitor
    target = world.layout.target_world_m
    core.submit(ResetTrial(who="t"))
    _run(core, world, 0.1)
    snap = core.snapshot()
    assert snap.trial_state == "idle" and snap.extra["scene_seed"] == 2
    assert world.layout.target_world_m == target
    assert world.monitor is not old_monitor
    assert devices.sim.trial_monitor.layout is world.layout


def test_console_side_renderer_follows_the_scene_seed():
    from app.sim.frames import SimFrameRenderer

    r = SimFrameRenderer("grasping", 1)
    w1 = build_sim_devices("grasping", 1).sim.world
    w7 = build_sim_devices("grasping", 7).sim.world
    img1 = r.render(w1.data.qpos, scene_seed=1)
    # what camera_frame() passes when extra["scene_seed"] changes
    img7 = r.render(w7.data.qpos, scene_seed=7)
    assert r.seed == 7 and r.model.nq == w7.model.nq
    assert img7.shape == img1.shape and not np.array_equal(img1, img7)
