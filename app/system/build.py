"""Build the devices and the core from one :class:`~app.system.config.SystemConfig`.

These two functions are the only way the system's parts are put together: the real-time
process runs them (``start_runtime`` hands them over as picklable partials), headless
trials call them in-process, tests call them to look at what a config really builds.

- :func:`build_devices`: one device per kind through the registry (``devices.<kind>.type``);
  when any of them is ``sim`` the MuJoCo world is built first (task ``runtime.task``,
  scene seed ``sim.seed``, the controller's workspace mapping taught to the simulated
  operator) and handed to the simulated devices; what the simulation adds beyond the four
  kinds is the set's typed :class:`~app.devices.sim_controls.SimControls`.
- :func:`build_core`: the runtime core over those devices with the controller, gaze and
  runtime sections, the live parameters of ``runtime.task`` (its preset boundary) and,
  when the gaze source is the simulated eye, the simulation's synthetic intent model.
"""

from __future__ import annotations

import os
import time
from typing import Any

from app.devices.base import DeviceSet
from app.devices.registry import KINDS, DeviceContext, build
from app.devices.sim_controls import SimControls
from app.gaze.config import GazeConfig
from app.runtime.api import TunableParams
from app.runtime.core import Core
from app.runtime.params import ParamSchema
from app.system.config import SystemConfig


def build_sim_world(cfg: SystemConfig, *, task: str | None = None, seed: int | None = None):
    """The simulated world (SIMULATION) of ``task`` (default ``runtime.task``) and scene
    ``seed`` (default ``sim.seed``), its operator taught the controller's mapping and its
    eye drawing on the gaze config's video pane. The operator is taught the mapping the
    core's controller uses: with ``workspace.orientation: camera_aligned`` it follows the
    watched camera's pose, which the world's camera gives (as the core passes
    ``devices.camera.T_world_camera`` to its controller)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.sim.world import SimWorld

    return SimWorld(
        task or cfg.runtime.task,
        seed=cfg.sim.seed if seed is None else seed,
        config=cfg.sim,
        device_to_world_for_camera=lambda T: cfg.controller.workspace.mapping(T).device_to_world,
        pane=cfg.gaze.video_pane.to_pane(),
    )


def device_context(cfg: SystemConfig, clock, *, sim_world: Any = None) -> DeviceContext:
    """What the device factories get besides their own config, from the system config:
    the clock, the simulated world (None: none), the controller's force limits, the
    runtime's arm limits and the video pane browser gaze maps by."""
    return DeviceContext(
        clock=clock,
        sim_world=sim_world,
        controller=cfg.controller,
        runtime=cfg.runtime,
        gaze_pane=cfg.gaze.video_pane.to_pane(),
    )


def build_devices(
    cfg: SystemConfig,
    *,
    task: str | None = None,
    seed: int | None = None,
    trial_monitor: bool = True,
    connect: bool = True,
) -> DeviceSet:
    """The device set ``cfg.devices`` describes (connected unless ``connect=False``).

    ``task``/``seed`` override ``runtime.task``/``sim.seed`` for the simulated world;
    ``trial_monitor=False`` leaves simulated trials undecided (benchmarks keep one trial
    open)."""
    types = cfg.devices.types()
    world = build_sim_world(cfg, task=task, seed=seed) if cfg.devices.any_sim else None
    clock = (lambda: float(world.t_s)) if world is not None else time.monotonic
    context = device_context(cfg, clock, sim_world=world)
    built = device_process_devices(cfg, clock)
    for kind in KINDS:
        if kind not in built:
            built[kind] = build(kind, getattr(cfg.devices, kind), context)
    sim = None
    if world is not None:
        # the simulated trial is judged only when every device is the simulation's
        judged = cfg.devices.all_sim and trial_monitor
        sim = SimControls(
            world=world,
            trial_monitor=world.current_monitor() if judged else None,
            operator_input=world.person,
            clock=clock,
        )
    elif set(types.values()) == {"fake"}:
        from app.devices.fake_set import fake_controls

        sim = fake_controls(built["haptic"], built["gaze"], clock)
    devices = DeviceSet(
        haptic=built["haptic"],
        gaze=built["gaze"],
        camera=built["depth"],
        robot=built["robot"],
        # a fake is no real device either: any sim or fake part labels the data simulated
        simulated=sim is not None or any(t in ("sim", "fake") for t in types.values()),
        sim=sim,
    )
    if connect:
        for d in devices.all():
            if not d.is_connected:
                d.connect()
    return devices


def build_sim_devices(
    task: str = "grasping", seed: int = 0, sim: Any = None, **kw: Any
) -> DeviceSet:
    """The all-simulated device set of ``task`` and scene ``seed`` with the defaults
    elsewhere and ``sim`` (a :class:`~app.sim.config.SimConfig`) as the sim section."""
    cfg = SystemConfig() if sim is None else SystemConfig(sim=sim)
    return build_devices(cfg, task=task, seed=seed, **kw)


def device_process_devices(cfg: SystemConfig, clock) -> dict[str, Any]:
    """The haptic device and the arm that run in the watchdog's device process (a real
    Touch / Kinova by default), as its proxies; empty when neither does."""
    from app.devices.registry import entry
    from app.devices.watchdog.wiring import start_for

    h, r = cfg.devices.haptic, cfg.devices.robot
    proc = start_for(
        haptic_cfg=h,
        haptic_factory=entry("haptic", str(h.type)).factory,
        robot_cfg=r,
        robot_factory=entry("robot", str(r.type)).factory,
        controller=cfg.controller,
        runtime=cfg.runtime,
        clock=clock,
    )
    if proc is None:
        return {}
    return {k: d for k, d in (("haptic", proc.haptic), ("robot", proc.robot)) if d is not None}


def trial_gaze_config(cfg: SystemConfig) -> GazeConfig:
    """The gaze config the core uses: ``cfg.gaze``, and when the gaze source is the
    simulated eye, ``sim.trial_gaze_filters`` filling the target filters ``gaze.target``
    leaves off (null). A filter set in ``gaze.target`` always wins."""
    gaze = cfg.gaze
    if cfg.devices.types()["gaze"] != "sim":
        return gaze
    f, t = cfg.sim.trial_gaze_filters, gaze.target
    target = t.model_dump()
    if t.ee_exclusion_radius_px is None:
        target["ee_exclusion_radius_px"] = f.ee_exclusion_radius_px
    if t.support_z_m is None and f.object_min_height_m is not None:
        target.update(support_z_m=0.0, min_height_m=f.object_min_height_m)
    return gaze.model_copy(update={"target": type(t).model_validate(target)})


def param_schema(cfg: SystemConfig) -> ParamSchema:
    """Ranges, presets and defaults of the live parameters (from ``cfg.controller``)."""
    return ParamSchema.from_controller_config(cfg.controller)


def initial_params(cfg: SystemConfig, **changes: Any) -> TunableParams:
    """The live parameters a runtime starts with: ``runtime.task``'s preset, then
    ``changes`` (e.g. ``mode=``, ``intent_adjusted=``)."""
    return param_schema(cfg).initial(changes.pop("task", cfg.runtime.task), **changes)


def build_core(
    devices: DeviceSet,
    cfg: SystemConfig,
    *,
    params: TunableParams | None = None,
    recorder: Any = None,
    intent_model: Any = None,
    first_trial_number: int = 1,
) -> Core:
    """The runtime core over ``devices``: the real controller and gaze pipeline from
    ``cfg``; the simulation's synthetic intent model when the gaze is the simulated eye
    and no ``intent_model`` is given (flagged ``intent_model_synthetic``)."""
    synthetic = False
    if intent_model is None and cfg.devices.types()["gaze"] == "sim":
        from app.sim.intent_fit import sim_intent_model_for

        intent_model = sim_intent_model_for(cfg.sim.eye)
        synthetic = True
    return Core(
        devices,
        controller_config=cfg.controller,
        gaze_config=trial_gaze_config(cfg),
        runtime_config=cfg.runtime,
        intent_model=intent_model,
        params=params if params is not None else initial_params(cfg),
        param_schema=param_schema(cfg),
        recorder=recorder,
        intent_model_synthetic=synthetic,
        first_trial_number=first_trial_number,
    )


def core_factory(
    cfg: SystemConfig,
    devices: DeviceSet,
    *,
    runtime_config,
    params,
    recorder,
    first_trial_number: int = 1,
) -> Core:
    """``start_runtime``'s core factory (``functools.partial(core_factory, cfg)``);
    ``runtime_config`` is ``cfg.runtime``, handed over by the core process."""
    return build_core(
        devices, cfg, params=params, recorder=recorder, first_trial_number=first_trial_number
    )
