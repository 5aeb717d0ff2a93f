"""The simulated system as the runtime runs it: factories for ``start_runtime`` (they
cross into the core process, so they are module-level and picklable), a synthetic
intent model, and the console-side camera renderer.

Everything built here is simulation: ``DeviceSet.simulated`` is True and snapshots say so;
the intent model is synthetic (``intent_model_synthetic`` in every snapshot) until a
model trained on people is given.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from app.devices.base import DeviceSet
from app.runtime.api import TunableParams
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core


def task_params(task: str, *, controller_config: Any = None, **changes: Any) -> TunableParams:
    """TunableParams with the task's preset boundary from the controller config (SPEC 6:
    cutting = set 2, grasping = set 5), then ``changes``."""
    from app.config.controller import ControllerConfig

    cfg = controller_config if controller_config is not None else ControllerConfig()
    b = cfg.task_boundary(task)
    preset = {
        "bottom_radius_m": b.bottom_radius_m,
        "height_m": b.height_m,
        "wall_angle_deg": b.wall_angle_deg,
    }
    return TunableParams(task=task, **{**preset, **changes})


def sim_device_factory(task: str, seed: int) -> DeviceSet:
    """The simulation's devices (``app.sim.world.make_sim_devices``), connected."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.sim.devices import make_sim_devices

    return make_sim_devices(task, seed)


def sim_core_factory(
    devices: DeviceSet, *, runtime_config: RuntimeConfig, params: TunableParams, recorder
) -> Core:
    """Core over the simulated devices, built exactly as headless trials build it
    (``app.sim.trial.build_sim_core``): the simulation's synthetic intent model, the
    trial gaze filters, the operator taught the controller's mapping."""
    from app.sim.trial import build_sim_core

    return build_sim_core(devices, params=params, runtime_config=runtime_config, recorder=recorder)


class SimFrameRenderer:
    """Renders the simulated camera's colour image from a qpos, in the process that
    calls it (the console), from its own MjModel/MjData copy of the same scene."""

    def __init__(self, task: str, seed: int) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.task = task
        self.camera = None
        self.set_seed(seed)

    def set_seed(self, seed: int) -> None:
        """Rebuild for the scene of ``seed`` (the snapshot's ``extra["scene_seed"]``)."""
        import mujoco

        from app.sim import scene
        from app.sim.camera import SimDepthCamera

        self._mj = mujoco
        self.seed = int(seed)
        self.model = scene.build_model(self.task, seed=self.seed)
        self.data = mujoco.MjData(self.model)
        if self.camera is None:
            self.camera = SimDepthCamera(self.model, self.data)
            self.camera.connect()
        else:
            self.camera.rebind(self.model, self.data)

    def render(self, qpos: np.ndarray) -> np.ndarray:
        n = min(len(qpos), self.model.nq)
        self.data.qpos[:n] = qpos[:n]
        self._mj.mj_forward(self.model, self.data)
        return self.camera.read_color()
