"""Every key of every shipped ``configs/*.yaml`` takes effect in the built system.

The walk: for each leaf key, a changed value goes in (every other key through ``--set``,
the rest through an edited copy of ``configs/``), the system is built the way the real-time
process builds it (:func:`app.system.build.build_devices` + :func:`build_core`), and what
the built parts run with -- the assist controller's settings, the parameter schema, the
intent tracker, the gaze path's filter / pane / targeter, the loop clocks and limits, the
devices, the simulated world's eye / operator / arm / monitor -- must differ from the
defaults' build. Keys only the real-time process reads are checked by starting it.

Keys listed in ``KNOWN_WITHOUT_EFFECT`` are read by no product path yet (each says why);
the walk checks they really have no effect, so the list cannot go stale silently.
"""

from __future__ import annotations

import os
import shutil

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import yaml  # noqa: E402

from app.config.base import CONFIG_DIR, ConfigError, read_yaml  # noqa: E402
from app.runtime.api import ParamsUpdate, SetParams  # noqa: E402
from app.system.build import build_core, build_devices  # noqa: E402
from app.system.config import SECTIONS, load_system_config  # noqa: E402

# Keys read only in the real-time process / by start_runtime: test_process_keys below.
PROCESS_KEYS = {
    "runtime.publish_rate_hz",
    "runtime.publish_on_gaze",
    "runtime.recording.enabled",
    "runtime.recording.dir",
    "runtime.recording.flush_interval_s",
    "runtime.recording.queue_max_batches",
    "runtime.recording.priority",
    "runtime.realtime.priority_enabled",
    "runtime.realtime.priority",
    "runtime.realtime.cpu_affinity",
    "runtime.realtime.spin_s",
    "runtime.study",
}

# Read by no product path yet, each with its reason (see the module docstring).
KNOWN_WITHOUT_EFFECT: dict[str, str] = {}

# A changed, valid value where the generic rule (bool flipped, number x0.9, ...) does not fit.
CHANGED = {
    "controller.tasks.cutting.target_offset_direction": "view_ray",
    "controller.tasks.grasping.target_offset_direction": "approach_axis",
    "controller.tasks.cutting.approach_axis_world": [0.0, 0.1, 1.0],
    "controller.tasks.grasping.approach_axis_world": [0.1, 0.0, 1.0],
    "controller.device.name": "Touch X",
    # the fixed rotation is what orientation: fixed uses (camera_aligned follows the camera)
    "controller.workspace.R_world_device": (
        "controller.workspace.orientation",
        "fixed",
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    ),
    "controller.workspace.orientation": "fixed",
    "controller.workspace.world_center_m": [0.44, 0.01, 0.25],
    "controller.workspace.world_min_m": [0.3, -0.33, 0.0],
    "controller.workspace.world_max_m": [0.6, 0.33, 0.5],
    "controller.workspace.device_center_m": [0.001, 0.0, 0.0],
    "controller.rendering.force_cap_n": 3.0,
    "controller.threshold": 0.55,
    "gaze.fixation.decision_delay_samples": 0,
    "gaze.fixation.min_duration_s": 0.02,
    "gaze.target.ee_exclusion_radius_px": 10.0,
    # support_z_m and min_height_m go together (one without the other is refused)
    "gaze.target.support_z_m": ("gaze.target.min_height_m", 0.01, 0.03),
    "gaze.target.min_height_m": ("gaze.target.support_z_m", 0.0, 0.03),
    "gaze.history_window_s": 2.0,
    "runtime.task": "cutting",
    "runtime.gaze_rate_hz": 30.0,
    "sim.participant": 3,
    "sim.seed": 2,
    "sim.eye.rate_hz": 120.0,
    "devices.gaze.type": "fake",
    "devices.haptic.type": "fake",
    "devices.depth.type": "fake",
    "devices.robot.type": "fake",
}
# A limit whose only effect is refusing what exceeds it: lowered below its rendered value.
REFUSED_AT_LOAD = {
    "controller.device.max_damping_n_s_per_m": (0.5, "exceeds the"),
    "controller.device.peak_force_n": (3.0, r"force_cap_n = 3.3 exceeds"),
}
# Gaze in degrees (a screen geometry) with the simulation's px-trained intent model: the
# tracker refuses to build, which is the key reaching it.
REFUSED_AT_BUILD = {
    "gaze.screen": (
        {"width_px": 1920, "height_px": 1080, "width_cm": 53.0, "height_cm": 30.0,
         "distance_cm": 60.0},
        "trained on gaze in 'px'",
    ),
}  # fmt: skip


def _leaves(data: dict, prefix: tuple = ()):
    for k, v in data.items():
        if isinstance(v, dict):
            yield from _leaves(v, (*prefix, str(k)))
        else:
            yield (*prefix, str(k)), v


def all_keys() -> list[str]:
    keys = []
    for name in SECTIONS:
        keys += [".".join((name, *p)) for p, _ in _leaves(read_yaml(CONFIG_DIR / f"{name}.yaml"))]
    return keys


def _changed(key: str, value):
    if key in CHANGED:
        return CHANGED[key]
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return round(value * 0.9, 9) if value else 0.01
    if isinstance(value, list) and all(isinstance(x, int | float) for x in value):
        return [round(x * 0.9, 9) if x else 0.01 for x in value]
    raise AssertionError(f"{key} = {value!r}: add a changed value to CHANGED")


def _set(data: dict, path: list[str], value) -> None:
    node = data
    for part in path[:-1]:
        part = int(part) if part.isdigit() and int(part) in node else part
        node = node[part]
    last = path[-1]
    node[int(last) if last.isdigit() and int(last) in node else last] = value


def load_changed(key: str, value, tmp_path, *, via_file: bool):
    """The system config with ``key`` set to ``value`` through --set or a copied file."""
    pairs = [(key, value)]
    if isinstance(value, tuple):  # a key that must change with a partner
        partner, v_partner, v_key = value
        pairs = [(partner, v_partner), (key, v_key)]
    if not via_file:
        return load_system_config(None, [f"{k}={yaml.safe_dump(v).strip()}" for k, v in pairs])
    d = tmp_path / "configs"
    if d.exists():
        shutil.rmtree(d)
    shutil.copytree(CONFIG_DIR, d)
    for k, v in pairs:
        section, *path = k.split(".")
        data = read_yaml(d / f"{section}.yaml")
        _set(data, path, v)
        (d / f"{section}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return load_system_config(d)


def fingerprint(cfg) -> dict:
    """What the built parts run with (read from the parts, not from ``cfg``)."""
    devices = build_devices(cfg)
    core = build_core(devices, cfg)
    pipe = core.gaze_pipeline
    tracker = pipe.tracker
    fp = {
        "params": core.params().model_dump(),
        "schema": core.param_schema.to_json(),
        "assist": repr(core.assist.settings),
        "tracker": None
        if tracker is None
        else (tracker.n, tracker.loss.limit_s, tracker.restart_after_loss),
        "tracking_loss_s": pipe.tracking_loss_s,
        "fixation": repr(pipe.fixation_config),
        "geometry": repr(pipe.geometry),
        "pane": repr(pipe.pane),
        "target": repr(pipe.target_config),
        "acquisition": repr(pipe.acquisition_config),
        "clocks": [(c.name, c.rate_hz, c.window) for c in core.task_clocks],
        "limits": core.limits,
        "devices": {
            k: type(d).__name__ for k, d in zip(("h", "g", "c", "r"), devices.all(), strict=False)
        },
        "gaze_device": (devices.gaze.rate_hz, getattr(devices.gaze, "fixate_px", None)),
        "depth_device": getattr(devices.camera, "depth_m", None),
        "robot_device": devices.robot.read_state().tool_pos_world_m,
    }
    world = devices.sim.world if devices.sim is not None else None
    if world is not None and hasattr(world, "eye"):
        n_arm = world.n_arm
        fp["world"] = {
            "seed": world.seed,
            "timestep": float(world.model.opt.timestep),
            "eye": (repr(world.eye.cfg), repr(world.eye.screen), repr(world.eye.pane)),
            "participant": repr(world.participant),
            "mapping": repr(world.mapping),
            "arm": repr(world.cfg.arm),
            "servo_gains": world.model.actuator_gainprm[:n_arm, 0].tolist(),
            "monitor": repr(world.monitor.cfg),
            "person": repr(world.person.cfg),
            "operator_clearance": float(world.operator.clear_z),
        }
    # the other task's settings, as switching to it through the command path gives them
    other = "cutting" if core.params().task == "grasping" else "grasping"
    core.submit(SetParams(update=ParamsUpdate(task=other)))
    core.tick(devices.sim.clock() if devices.sim is not None else 0.0)
    fp["assist_other_task"] = repr(core.assist.settings)
    fp["params_other_task"] = core.params().model_dump()
    for d in devices.all():
        d.close()
    return fp


@pytest.fixture(scope="module")
def reference():
    return fingerprint(load_system_config(None))


def test_the_walk_covers_every_key():
    keys = set(all_keys())
    assert keys >= PROCESS_KEYS and set(KNOWN_WITHOUT_EFFECT) <= keys
    assert set(REFUSED_AT_LOAD) <= keys and set(REFUSED_AT_BUILD) <= keys
    assert len(keys) > 150  # the shipped files, not an empty walk


@pytest.mark.parametrize("key", [k for k in all_keys() if k not in PROCESS_KEYS])
def test_key_takes_effect_in_the_built_system(key, reference, tmp_path):
    section, *path = key.split(".")
    value = dict(_leaves(read_yaml(CONFIG_DIR / f"{section}.yaml")))[tuple(path)]
    via_file = all_keys().index(key) % 2 == 1
    if key in REFUSED_AT_LOAD:
        lower, message = REFUSED_AT_LOAD[key]
        with pytest.raises(ConfigError, match=message):
            load_changed(key, lower, tmp_path, via_file=via_file)
        return
    if key in REFUSED_AT_BUILD:
        changed, message = REFUSED_AT_BUILD[key]
        with pytest.raises(ValueError, match=message):
            fingerprint(load_changed(key, changed, tmp_path, via_file=via_file))
        return
    cfg = load_changed(key, _changed(key, value), tmp_path, via_file=via_file)
    got = fingerprint(cfg)
    differs = sorted(k for k in set(got) | set(reference) if got.get(k) != reference.get(k))
    if key in KNOWN_WITHOUT_EFFECT:
        assert not differs, f"{key} now takes effect ({differs}): drop it from the list"
    else:
        assert differs, f"{key}: changed, but nothing the built system runs with changed"


def _fake_devices() -> list[str]:
    return [f"devices.{k}.type=fake" for k in ("gaze", "haptic", "depth", "robot")] + [
        "devices.gaze.fixate_px=[400, 300]"
    ]


def test_process_keys_reach_the_real_time_process(tmp_path):
    """The keys only the core process and its starter read: two starts of the real
    runtime (over the fakes, to be quick), each with every such key changed."""
    import time

    from app.runtime.api import StartTrial, StopTrial
    from app.system.runtime import start_runtime

    rec = tmp_path / "rec"
    cfg = load_system_config(
        None,
        _fake_devices()
        + [
            "runtime.recording.enabled=true",
            f"runtime.recording.dir={rec}",
            "runtime.recording.flush_interval_s=0.02",
            "runtime.recording.queue_max_batches=64",
            "runtime.recording.priority=20",
            "runtime.study=walk-study",
            "runtime.publish_rate_hz=50",
            "runtime.publish_on_gaze=false",
            "runtime.realtime.priority=60",
            "runtime.realtime.cpu_affinity=[0]",
            "runtime.realtime.spin_s=0.0002",
        ],
    )
    h = start_runtime(cfg)
    try:
        assert h.recording and h.recording_queue_max_batches == 64
        if h.sched_fifo_granted:  # the recorder runs SCHED_FIFO at its own, lower priority
            assert os.sched_getparam(h.recorder_pid).sched_priority == 20
        h.submit(StartTrial(who="walk"))
        end = time.monotonic() + 30.0
        while h.ticks() < 300 and time.monotonic() < end:
            time.sleep(0.02)
        h.submit(StopTrial(who="walk"))
        time.sleep(0.2)
    finally:
        report = h.close()
    assert report["loop_settings"] == {
        "haptic_rate_hz": 1000.0,
        "spin_s": 0.0002,
        "publish_rate_hz": 50.0,
        "publish_on_gaze": False,
        "recording_flush_interval_s": 0.02,
    }
    assert "affinity [0]" in report["realtime_message"]
    assert "SCHED_FIFO 60" in report["realtime_message"]
    assert any("walk-study" in str(p) for p in rec.rglob("*"))  # recordings of the study

    cfg2 = load_system_config(
        None,
        _fake_devices()
        + ["runtime.recording.enabled=false", "runtime.realtime.priority_enabled=false"],
    )
    h2 = start_runtime(cfg2)
    try:
        assert not h2.recording and h2.recording_queue_max_batches is None
    finally:
        report2 = h2.close()
    assert "real-time priority disabled" in report2["realtime_message"]
