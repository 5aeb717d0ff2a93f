"""Simulated devices, eye, operator's hand and trial detectors (mechanisms)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.devices.base import (  # noqa: E402
    DepthCamera,
    DeviceDisconnected,
    GazeSource,
    HapticDevice,
    RobotArm,
    RobotCommand,
)
from app.sim import layout, mjcf_names, robot_spec, scene  # noqa: E402
from app.sim.config import DetectorConfig, OperatorPopulation, SimConfig  # noqa: E402
from app.sim.eye import px_per_deg  # noqa: E402
from app.sim.operator import AffineMap, OperatorFeedback, SimOperator, draw_participant  # noqa: E402
from app.system.build import build_sim_devices  # noqa: E402


@pytest.fixture
def grasp_devices():
    ds = build_sim_devices("grasping", 4)
    yield ds
    for d in ds.all():
        d.close()


def test_device_set_implements_the_protocols(grasp_devices):
    ds = grasp_devices
    assert ds.simulated is True
    assert isinstance(ds.haptic, HapticDevice)
    assert isinstance(ds.gaze, GazeSource)
    assert isinstance(ds.camera, DepthCamera)
    assert isinstance(ds.robot, RobotArm)
    # the core's handle on the monitor follows the world's current one (across resets)
    assert ds.sim.trial_monitor.layout is ds.sim.world.monitor.layout


def test_disconnected_devices_raise_and_bad_force_is_refused_and_zeroed(grasp_devices):
    ds = grasp_devices
    w = ds.sim.world
    ds.haptic.write_force((0.2, 0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        ds.haptic.write_force((math.nan, 0.0, 0.0))
    assert w.stylus_force_device_n == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        ds.robot.command(RobotCommand((0.5, math.inf, 0.1), False))
    ds.haptic.close()
    with pytest.raises(DeviceDisconnected):
        ds.haptic.read()
    ds.haptic.close()  # idempotent
    ds.robot.hold()  # the safe state is always allowed


def test_robot_tracks_commands_and_holds(grasp_devices):
    ds = grasp_devices
    w = ds.sim.world
    goal = (0.5, 0.1, 0.25)
    for _ in range(1500):
        ds.robot.command(RobotCommand(goal, False))
        w.step(0.001)
    st = ds.robot.read_state()
    assert np.linalg.norm(np.subtract(st.tool_pos_world_m, goal)) < 0.01
    ds.robot.hold()
    held = np.array(ds.robot.read_state().tool_pos_world_m)
    for _ in range(500):
        w.step(0.001)
    assert ds.robot.read_state().holding
    assert np.linalg.norm(np.array(ds.robot.read_state().tool_pos_world_m) - held) < 0.005


def _tool_vs_20hz_commands(config: SimConfig | None = None) -> tuple[float, float]:
    """Command the tool in 6 mm steps at 20 Hz (as the runtime does) along a slanted line,
    then hold the last command; the most the tool got ahead of (along the line) and
    beside (across it) the command it was going to (m)."""
    ds = build_sim_devices("cutting", 0, config)
    w = ds.sim.world
    for _ in range(300):
        w.step(0.001)
    p0 = np.array(w.tool_world_m())
    u = np.array([0.0, -1.0, -0.5]) / np.sqrt(1.25)
    ahead = beside = 0.0
    for k in range(16):
        c = p0 + u * 0.006 * min(k + 1, 10)
        ds.robot.command(RobotCommand(tuple(float(v) for v in c), False))
        for _ in range(50):
            w.step(0.001)
            e = np.array(w.tool_world_m()) - c
            ahead = max(ahead, float(e @ u))
            beside = max(beside, float(np.linalg.norm(e - (e @ u) * u)))
    return ahead, beside


def test_arm_follows_20hz_commands_without_overshooting_them():
    # the tool must not run past an (allowed) command it is stopping at, nor off the
    # line between commands: the ~2 Hz servos it had went 2.5 mm ahead and 1.2 mm beside
    ahead, beside = _tool_vs_20hz_commands()
    assert ahead < 0.0015
    assert beside < 0.0005
    soft = SimConfig.model_validate({"arm": {"servo_natural_freq_rad_s": 14.0}})
    ahead_soft, beside_soft = _tool_vs_20hz_commands(soft)
    assert ahead_soft > ahead and beside_soft > 2 * beside  # the check can tell them apart


def test_arm_servo_gains_follow_the_inertia_and_refuse_bad_input():
    kp, kv = robot_spec.arm_servo_gains(4.0, natural_freq_rad_s=50.0, damping_ratio=1.0)
    assert kp == pytest.approx(10000.0) and kv == pytest.approx(400.0)
    with pytest.raises(ValueError, match="must be > 0"):
        robot_spec.arm_servo_gains(0.0)
    w = build_sim_devices("grasping", 0).sim.world
    a = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_ACTUATOR, mjcf_names.ARM_JOINTS[0])
    assert w.model.actuator_gainprm[a, 0] == pytest.approx(4.0 * 50.0**2)


def test_gaze_samples_at_the_tracker_rate_with_blinks_and_on_target_look_ahead():
    cfg = SimConfig.model_validate({"eye": {"rate_hz": 120.0, "blink_interval_s": 1.0}})
    ds = build_sim_devices("grasping", 2, cfg)
    w = ds.sim.world
    samples = []
    for _ in range(4800):  # 4.8 s: scan (2 s) then look-ahead at the target
        w.step(0.001)
        samples += ds.gaze.read_new()
    t = np.array([s.t_s for s in samples])
    assert abs(len(samples) - 4.8 * 120) <= 2
    np.testing.assert_allclose(np.diff(t), 1 / 120, atol=1e-9)
    valid = np.array([s.valid for s in samples])
    assert 0.02 < 1 - valid.mean() < 0.5  # blinks (and maybe a loss) happened
    # during the look-ahead (after the first 0.4 s of it) the gaze is on the target
    k = w.camera.intrinsics
    u, v, _ = w.camera.project(w.layout.target_surface_world_m)
    tx, ty = w.eye.image_to_screen(u, v)
    sel = (t > 2.4) & valid
    d_deg = np.hypot(
        [s.x_px - tx for s, m in zip(samples, sel, strict=True) if m],
        [s.y_px - ty for s, m in zip(samples, sel, strict=True) if m],
    )
    d_deg /= px_per_deg(cfg.screen)
    assert np.median(d_deg) < 1.0
    assert k.width_px == 640


def test_hand_impedance_settles_at_force_over_stiffness():
    p = draw_participant(OperatorPopulation(), 3)
    mapping = AffineMap(A=np.eye(3) * 4.0, b=np.zeros(3))
    op = SimOperator(
        p,
        task="grasping",
        target_world_m=(0.5, 0.0, 0.1),
        clearance_z_world_m=0.2,
        camera_axis_world=np.array([1.0, 0.0, 0.0]),
        mapping=mapping,
        start_world_m=(0.0, 0.0, 0.0),
        reach_start_s=100.0,  # stays waiting: equilibrium fixed at the start
        rng=np.random.default_rng(0),
    )
    fb = OperatorFeedback(tool_world_m=(0.0, 0.0, 0.0))
    f = (0.3, 0.0, -0.15)
    for i in range(5000):
        if i % 10 == 0:
            op.decide(i * 1e-3, 0.01, fb)
        op.dynamics(1e-3, f)
    k = p.hand_stiffness_n_per_m
    np.testing.assert_allclose(op.x, np.array(f) / k, atol=2e-4)


def test_participants_are_seeded_and_differ():
    pop = OperatorPopulation()
    assert draw_participant(pop, 5) == draw_participant(pop, 5)
    assert draw_participant(pop, 5) != draw_participant(pop, 6)


# ---- detectors on constructed failures ---------------------------------------------


def _world(task, seed=1, **det):
    cfg = SimConfig(detectors=DetectorConfig(**det))
    return build_sim_devices(task, seed, cfg).sim.world


def _free_qadr(w, name):
    m = w.model
    return m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]


def test_undisturbed_scene_stays_undecided():
    w = _world("grasping")
    for _ in range(300):
        w.step(0.001)
    assert w.monitor.update() is None


def test_obstacle_disturbed_fires():
    w = _world("grasping")
    a = _free_qadr(w, w.layout.obstacles[0].name)
    w.data.qpos[a] += 0.03  # pushed 3 cm
    mujoco.mj_forward(w.model, w.data)
    assert w.monitor.update() == (False, "obstacle_disturbed")


def test_ball_dropped_fires_when_the_ball_leaves_the_stand_not_in_hand():
    w = _world("grasping")
    a = _free_qadr(w, mjcf_names.BALL_BODY)
    w.data.qpos[a : a + 3] = (w.layout.ball_center_world_m[0] + 0.08, 0.3, layout.BALL_RADIUS_M)
    mujoco.mj_forward(w.model, w.data)
    assert w.monitor.update() == (False, "ball_dropped")


def test_grasp_and_lift_is_success():
    ds = build_sim_devices("grasping", 1)
    w = ds.sim.world
    b = np.array(w.layout.ball_center_world_m)

    def go(p, close, secs):
        for _ in range(int(secs * 1000)):
            ds.robot.command(RobotCommand(tuple(p), close))
            w.step(0.001)

    go(b + [0, 0, 0.15], False, 1.2)
    go(b, False, 1.2)
    go(b, True, 0.8)
    go(b + [0, 0, 0.12], True, 1.2)
    assert w.monitor.update() == (True, None)


def _cut_at(w, ds, p):
    for close in (False, True):
        for _ in range(1200 if not close else 400):
            ds.robot.command(RobotCommand(tuple(p), close))
            w.step(0.001)
    return w.monitor.update()


def test_cut_in_zone_succeeds_and_outside_fails():
    ds = build_sim_devices("cutting", 2)
    w = ds.sim.world
    lay = w.layout
    above = (lay.strip_x_world_m, lay.zone_center_y_world_m, 0.25)
    for _ in range(1000):
        ds.robot.command(RobotCommand(above, False))
        w.step(0.001)
    assert _cut_at(w, ds, lay.target_world_m) == (True, None)

    ds = build_sim_devices("cutting", 2)
    w = ds.sim.world
    y_out = lay.zone_center_y_world_m + (0.06 if lay.zone_center_y_world_m < 0 else -0.06)
    for _ in range(1000):
        ds.robot.command(RobotCommand((lay.strip_x_world_m, y_out, 0.25), False))
        w.step(0.001)
    p = (lay.strip_x_world_m, y_out, lay.target_world_m[2])
    assert _cut_at(w, ds, p) == (False, "cut_outside_zone")


def test_cut_away_from_the_strip_is_a_miss_not_a_decision():
    ds = build_sim_devices("cutting", 2)
    w = ds.sim.world
    lay = w.layout
    p = (lay.strip_x_world_m - 0.05, lay.zone_center_y_world_m, 0.2)
    assert _cut_at(w, ds, p) is None
    assert w.monitor.cuts == []


def test_scissors_on_the_strips_edge_push_it_off_its_place_a_failure():
    # the cutting point 2.8 cm behind the strip (away from the camera: the depth error
    # the operator cannot see): the open blade comes down on the strip's top edge in the
    # outer part of the scissors' V and presses it down
    ds = build_sim_devices("cutting", 2)
    w = ds.sim.world
    lay = w.layout
    x = lay.strip_x_world_m - 0.028
    for _ in range(1000):
        ds.robot.command(RobotCommand((x, lay.zone_center_y_world_m, 0.25), False))
        w.step(0.001)
    assert w.monitor.strip_displacement_m() == pytest.approx((0.0, 0.0), abs=1e-3)
    p = (x, lay.zone_center_y_world_m, lay.target_world_m[2])
    verdict = None
    for _ in range(3000):
        ds.robot.command(RobotCommand(p, False))
        w.step(0.001)
        verdict = w.monitor.update()
        if verdict is not None:
            break
    assert verdict == (False, "strip_pushed")
    assert w.monitor.cuts == []


def test_the_strip_collides_with_the_tool_only():
    m = scene.build_model("cutting", seed=1)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, mjcf_names.STRIP_GEOM)
    post = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "post_0")
    blade = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "arm/tool/blade_a")

    def collide(a, b):
        return bool(
            (m.geom_contype[a] & m.geom_conaffinity[b])
            or (m.geom_contype[b] & m.geom_conaffinity[a])
        )

    assert collide(g, blade) and not collide(g, post)


def test_surroundings_hit_fires_on_contact_with_the_table():
    ds = build_sim_devices("cutting", 2)
    w = ds.sim.world
    lay = w.layout
    p = (lay.strip_x_world_m - 0.08, lay.zone_center_y_world_m - 0.05, -0.05)  # into the table
    for _ in range(3000):
        ds.robot.command(RobotCommand(p, False))
        w.step(0.001)
        if w.monitor.success is not None:
            break
    assert w.monitor.update() == (False, "surroundings_hit")


def test_timeout_fires():
    w = _world("grasping", timeout_s=0.2)
    for _ in range(250):
        w.step(0.001)
    assert w.monitor.update() == (False, "timeout")


def test_reset_starts_a_fresh_trial_world_on_a_running_clock():
    ds = build_sim_devices("grasping", 3)
    w = ds.sim.world
    a = _free_qadr(w, w.layout.obstacles[0].name)
    w.data.qpos[a] += 0.05
    for _ in range(200):
        w.step(0.001)
    assert w.monitor.update() == (False, "obstacle_disturbed")
    t = w.t_s
    w.reset(seed=4)
    assert w.seed == 4 and w.t0_s == t and w.t_s == t  # the core's clock never goes back
    assert ds.camera.model is w.model  # the same camera device, on the new scene
    assert w.monitor.update() is None
    assert w.layout == layout.object_layout("grasping", seed=4)
    for _ in range(100):
        w.step(0.001)
    samples = ds.gaze.read_new()
    assert samples and all(s.t_s >= t for s in samples[-5:])


def test_sim_config_errors_name_the_key_and_range(tmp_path):
    from app.config.base import ConfigError
    from app.system.config import load_system_config

    with pytest.raises(ConfigError, match=r"eye\.rate_hz = 500.*<= 120"):
        load_system_config(None, ["sim.eye.rate_hz=500"])
    bad = tmp_path / "sim.yaml"
    bad.write_text("detectors:\n  timeout_seconds: 3\n")
    with pytest.raises(ConfigError, match="unknown key 'detectors.timeout_seconds'"):
        load_system_config(bad)


def test_eye_glances_during_the_reach_but_not_in_the_final_approach():
    from app.sim.config import EyeConfig, ScreenConfig
    from app.sim.eye import Attention, PanePlacement, SimEye

    eye = SimEye(
        EyeConfig(glance_interval_s=0.5),
        ScreenConfig(),
        (640, 480),
        lambda p: (p[0], p[1]),  # "world" points are image px here
        pane=PanePlacement(320.0, 60.0, 1280.0, 960.0),
        rng=np.random.default_rng(1),
    )
    att = Attention(
        target_world_m=(320, 240, 0), tool_world_m=(100, 100, 0), obstacles_world_m=((500, 400, 0),)
    )
    kinds = set()
    eye.set_phase("reach", 0.0)
    for k in range(1, 600):  # 10 s at 60 Hz
        eye.advance(k / 60, att)
        kinds.add(eye.aim_kind)
    assert {"target", "tool"} <= kinds
    eye.set_phase("approach", 10.0)
    for k in range(601, 700):
        eye.advance(k / 60, att)
    later = set()
    for k in range(700, 1000):
        eye.advance(k / 60, att)
        later.add(eye.aim_kind)
    assert later == {"target"}
