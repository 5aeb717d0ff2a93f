"""Start the real-time runtime (the core in its own process) and the console from one
system config: what ``gazeguide demo`` and ``gazeguide serve`` run."""

from __future__ import annotations

import functools
from typing import Any

from app.runtime.process import RuntimeProcessHandle
from app.runtime.process import start_runtime as start_core_process
from app.system.build import build_devices, core_factory, initial_params, param_schema
from app.system.config import SystemConfig


def start_runtime(
    cfg: SystemConfig,
    *,
    record: bool | None = None,
    recording_dir: str | None = None,
    trial_monitor: bool = True,
    **kw: Any,
) -> RuntimeProcessHandle:
    """The core process for ``cfg`` (devices, controller, gaze, runtime sections), its
    recorder (``runtime.recording``, study ``runtime.study``) and, when the scene is
    simulated, the camera image rendered console-side. When recording, the first trial's
    number follows the study's last recorded one. ``kw`` goes to
    :func:`app.runtime.process.start_runtime` (``keep_periods``, ``start_timeout_s``)."""
    rec = cfg.runtime.recording
    record = rec.enabled if record is None else record
    factory = functools.partial(core_factory, cfg, first_trial_number=1)
    if record:
        # a recorded study's trial numbers continue across runs and core restarts: the
        # core process reads the last one from the index each time it starts
        factory = functools.partial(_recorded_core_factory, cfg, recording_dir or rec.dir)
    frames = None
    if cfg.devices.any_sim:
        from app.sim.frames import SimFrameRenderer

        frames = functools.partial(SimFrameRenderer, cfg.runtime.task, cfg.sim.seed)
    return start_core_process(
        device_factory=functools.partial(build_devices, cfg, trial_monitor=trial_monitor),
        core_factory=factory,
        runtime_config=cfg.runtime,
        params=initial_params(cfg),
        param_schema=param_schema(cfg),
        record=record,
        recording_dir=recording_dir,
        study=cfg.runtime.study,
        frame_renderer_factory=frames,
        **kw,
    )


def _recorded_core_factory(cfg: SystemConfig, runs_dir: str, devices, **kw: Any):
    """:func:`core_factory` whose first trial follows the study's last recorded one."""
    from app.runtime.recorder import last_trial_number

    first = last_trial_number(runs_dir, cfg.runtime.study) + 1
    return core_factory(cfg, devices, first_trial_number=first, **kw)


def console_scene(cfg: SystemConfig) -> tuple[str, int] | None:
    """(task, scene seed) of the simulated scene the console mirrors; None without one."""
    return (cfg.runtime.task, cfg.sim.seed) if cfg.devices.any_sim else None


def scene_model(key: tuple[str, int]):
    """The MjModel of the task scene ``key`` = (task, seed) that the console mirrors."""
    from app.sim.scene import build_model

    task, seed = key
    return build_model(task, seed=seed)


def build_console(cfg: SystemConfig, runtime, console_config=None, *, owns_runtime: bool = True):
    """The console (viser scene and panels, HTTP API) over ``runtime``, mirroring the
    task scene (the simulated one ``cfg`` builds, else the task's scene with seed 0,
    posed from the snapshots). ``console_config``: where it listens."""
    import dataclasses

    from app.server.console import Console, ConsoleConfig

    console_config = console_config if console_config is not None else ConsoleConfig()
    # the force plot reaches the device's peak force
    peak = cfg.controller.device.peak_force_n
    console_config = dataclasses.replace(console_config, force_plot_max_n=peak)
    return Console(
        runtime,
        config=console_config,
        owns_runtime=owns_runtime,
        scene=console_scene(cfg),
        model_factory=scene_model,
        intent_collection=intent_collection_settings(cfg),
    )


# gaze types whose samples the collection page cannot take from a tracker: it records
# the page's own mouse then (the demo's gaze source)
_PAGE_GAZE_TYPES = ("sim", "fake", "browser")


def intent_collection_settings(cfg: SystemConfig):
    """The collection page's gaze source as the system is configured: the page's mouse
    with a simulated, fake or browser gaze source; otherwise the configured tracker,
    which the server records on its own clock (a second connection to it, beside the
    core's: LSL inlets and SDK subscriptions allow several)."""
    import time

    from app.devices.registry import build, entry
    from app.server.routers.intent import CollectionSettings
    from app.system.build import device_context

    gaze = cfg.devices.gaze
    if gaze.type in _PAGE_GAZE_TYPES:
        return CollectionSettings()
    context = device_context(cfg, time.monotonic)
    rate = getattr(gaze, "rate_hz", None)
    return CollectionSettings(
        gaze_source="server",
        tracker=f"{gaze.type}: {entry('gaze', gaze.type).summary}",
        rate_hz=float(rate) if rate else 60.0,
        gaze_source_factory=functools.partial(build, "gaze", gaze, context),
    )
