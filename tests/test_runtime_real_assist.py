"""Core with the team's real assist controller (app.controller.assist) over fakes."""

from __future__ import annotations

import math

import pytest

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import EStop, ParamsUpdate, Rearm, SetParams
from app.runtime.assist_adapter import ControllerAssist
from app.runtime.core import Core
from app.runtime.fakes import FakeGazePipeline
from app.runtime.params import default_schema


def task_params(task, **changes):
    """The task's preset boundary (embedded controller defaults), then ``changes``."""
    return default_schema().initial(task, **changes)


def _run(core, clock, s):
    for _ in range(int(s * 1000)):
        clock.t_s += 1e-3
        core.tick(clock.t_s)


def test_guidance_pulls_toward_gazed_target_and_estop_zeroes():
    clock = FakeClock()
    dev = make_fake_devices(clock)
    params = task_params("grasping", mode="guidance", intent_adjusted=False)
    assist = ControllerAssist(params=params)
    ws = assist.settings.workspace
    dev.haptic.pos_device_m = ws.device_center_m
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), params=params)
    # a target somewhere in front of the workspace centre, gazed through the fake camera
    p_c = ws.device_to_world(ws.device_center_m)
    u = 320 + 500 * (p_c[0] + 0.1) / 1.0  # fake camera: 1 m above z=0, looking down
    v = 240 - 500 * p_c[1] / 1.0
    dev.gaze.fixate_px = (u, v)
    _run(core, clock, 2.0)
    s = core.snapshot()
    assert s.target_world_m is not None
    # grasping: the controller config's offset (ball radius) moves the gazed surface point
    # (on the z = 0 plane) one radius further along the camera's viewing ray
    cam = dev.camera.T_world_camera[:3, 3]
    ray = [s.target_world_m[i] - cam[i] for i in range(3)]
    ray_len = math.sqrt(sum(r * r for r in ray))
    gazed_z_along_ray = s.target_world_m[2] - 0.0335 * ray[2] / ray_len
    assert gazed_z_along_ray == pytest.approx(0.0, abs=1e-6)
    assert s.target_world_m[2] < -0.02
    f = dev.haptic.last_force
    assert math.sqrt(sum(x * x for x in f)) > 0.01
    # the pull has a positive component toward the target (in world axes)
    fw = ws.force_device_to_world(f)
    to_t = [s.target_world_m[i] - s.stylus_world_m[i] for i in range(3)]
    assert sum(a * b for a, b in zip(fw, to_t, strict=True)) > 0
    assert s.boundary_rendered["height_m"] >= 0.0
    assert s.force_average_n > 0.005  # the continuous rating's moving average
    core.submit(EStop(who="t"))
    _run(core, clock, 0.01)
    assert dev.haptic.last_force == (0.0, 0.0, 0.0) and dev.robot.holding
    # after the e-stop every force in the status reads 0, the averaged force included
    from app.server.telemetry import snapshot_to_json

    st = snapshot_to_json(core.snapshot())
    assert st["force_device_n"] == [0.0, 0.0, 0.0] and st["force_norm_n"] == 0.0
    assert st["guidance_force_world_n"] == [0.0, 0.0, 0.0]
    assert st["force_average_n"] == 0.0
    core.submit(Rearm(who="t"))
    _run(core, clock, 0.01)
    assert core.snapshot().force_average_n < 0.005  # restarted from zero at the re-arm


def test_set_params_rebuilds_controller_settings():
    clock = FakeClock()
    dev = make_fake_devices(clock)
    params = task_params("cutting")
    assist = ControllerAssist(params=params)
    dev.haptic.pos_device_m = assist.settings.workspace.device_center_m
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), params=params)
    _run(core, clock, 0.05)
    core.submit(SetParams(ParamsUpdate(boundary_stiffness_n_per_m=100.0, sigma=0.3), who="t"))
    _run(core, clock, 0.01)
    assert assist.settings.boundary_stiffness_n_per_m == 100.0
    assert assist.settings.sigma == (0.3, 0.3, 0.3)
    assert not core.snapshot().faults


def _norm(v):
    return math.sqrt(sum(x * x for x in v))


def test_first_force_after_rearm_ramps_from_the_rendered_zero():
    """Stylus pressed into the boundary, e-stop (zero rendered while the controller keeps
    stepping), Rearm: the first force is one per-tick rate step from zero, not the
    force the controller kept computing in the safe state."""
    clock = FakeClock()
    dev = make_fake_devices(clock)
    params = task_params("grasping", mode="boundary", intent_adjusted=False)
    assist = ControllerAssist(params=params)
    ws = assist.settings.workspace
    dmax_n = assist.settings.force_rate_n_per_s * 1e-3
    c = ws.device_center_m
    dev.haptic.pos_device_m = c
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), params=params)
    p_c = ws.device_to_world(c)
    dev.gaze.fixate_px = (320 + 500 * (p_c[0] + 0.1), 240 - 500 * p_c[1])
    _run(core, clock, 2.0)
    for i in range(1000):  # press slowly down into the bottom plane (device -y)
        dev.haptic.pos_device_m = (c[0], c[1] - 0.06 * i / 1000, c[2])
        _run(core, clock, 0.001)
    pressed_n = _norm(dev.haptic.last_force)
    assert pressed_n > 2.5 * dmax_n  # the wall pushes back well beyond one rate step
    core.submit(EStop(who="t"))
    _run(core, clock, 0.2)
    assert core.holding and dev.haptic.last_force == (0.0, 0.0, 0.0)
    core.submit(Rearm(who="t"))
    n0 = len(dev.haptic.forces)
    _run(core, clock, 0.001)
    assert not core.holding
    first_n = _norm(dev.haptic.forces[n0])
    assert first_n <= dmax_n + 1e-9
    _run(core, clock, 0.05)  # and it comes back to the wall's force, ramped
    assert _norm(dev.haptic.last_force) == pytest.approx(pressed_n, rel=0.05)


def test_first_force_after_stale_stylus_recovers_ramps_from_zero():
    clock = FakeClock()
    dev = make_fake_devices(clock)
    params = task_params("grasping", mode="boundary", intent_adjusted=False)
    assist = ControllerAssist(params=params)
    ws = assist.settings.workspace
    dmax_n = assist.settings.force_rate_n_per_s * 1e-3
    c = ws.device_center_m
    dev.haptic.pos_device_m = c
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), params=params)
    p_c = ws.device_to_world(c)
    dev.gaze.fixate_px = (320 + 500 * (p_c[0] + 0.1), 240 - 500 * p_c[1])
    _run(core, clock, 2.0)
    for i in range(1000):
        dev.haptic.pos_device_m = (c[0], c[1] - 0.06 * i / 1000, c[2])
        _run(core, clock, 0.001)
    assert _norm(dev.haptic.last_force) > 2.5 * dmax_n
    dev.haptic.stale_by_s = 1.0
    _run(core, clock, 0.1)
    assert core.holding and dev.haptic.last_force == (0.0, 0.0, 0.0)
    dev.haptic.stale_by_s = 0.0
    n0 = len(dev.haptic.forces)
    _run(core, clock, 0.001)
    assert not core.holding
    assert _norm(dev.haptic.forces[n0]) <= dmax_n + 1e-9
