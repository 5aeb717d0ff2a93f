"""The simulated system as the runtime runs it: factories for ``start_runtime`` (they
cross into the core process, so they are module-level and picklable), a synthetic
intent model, and the console-side camera renderer.

Everything built here is simulation: ``DeviceSet.simulated`` is True and snapshots say so;
the intent model is synthetic (``intent_model_synthetic`` in every snapshot) until a
model trained on people is given.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import numpy as np

from app.devices.base import DeviceSet
from app.runtime.api import TunableParams
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core

log = logging.getLogger("app.runtime.sim_setup")

# SPEC 6: cutting = set 2 (30 deg, 5 cm, 5 cm), grasping = set 5 (60 deg, 5 cm, 3 cm)
TASK_PRESETS = {
    "grasping": {"wall_angle_deg": 60.0, "height_m": 0.05, "bottom_radius_m": 0.03},
    "cutting": {"wall_angle_deg": 30.0, "height_m": 0.05, "bottom_radius_m": 0.05},
}


def task_params(task: str, **changes: Any) -> TunableParams:
    """TunableParams with the task's preset boundary (SPEC 6)."""
    return TunableParams(task=task, **{**TASK_PRESETS[task], **changes})


def synthetic_intent_model(rate_hz: float, *, unit: str = "px", seed: int = 0):
    """A naive Bayes intent model fitted on synthetic features (fixation noise of a few
    px vs. gaze scattered over the screen). Labelled synthetic in its metadata."""
    from app.controller.intent import IntentModel, gaze_features

    rng = np.random.default_rng(seed)
    n = round(2.0 * rate_hz)
    X, y = [], []
    for _ in range(60):
        s = rng.uniform(1.0, 6.0)
        X.append(gaze_features(s * rng.standard_normal(n), s * rng.standard_normal(n)))
        y.append(1)
        X.append(gaze_features(rng.uniform(0, 1500, n), rng.uniform(0, 1000, n)))
        y.append(0)
    return IntentModel(rate_hz=rate_hz, unit=unit, metadata={"synthetic": True}).fit(X, y)


def sim_device_factory(task: str, seed: int) -> DeviceSet:
    """The simulation's devices (``app.sim.world.make_sim_devices``), connected."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.sim.world import make_sim_devices

    return make_sim_devices(task, seed)


def sim_core_factory(
    devices: DeviceSet, *, runtime_config: RuntimeConfig, params: TunableParams, recorder
) -> Core:
    """Core over the simulated devices: the real gaze pipeline with a synthetic intent
    model, and the real assist controller when ``app.controller.assist`` is there (else
    a stand-in that applies no boundary, with a warning)."""
    from app.runtime.adapters import ComponentMissing, make_assist
    from app.runtime.real_adapters import RealGazePipeline

    try:  # the simulation's own model, fitted on its synthetic eye (labelled synthetic)
        from app.sim.intent_fit import load_sim_intent_model

        model = load_sim_intent_model()
    except ImportError:
        model = synthetic_intent_model(float(devices.gaze.rate_hz))
    gaze = RealGazePipeline(
        gaze_config=None, intent_model=model, gaze=devices.gaze, camera=devices.camera
    )
    try:
        assist = make_assist(controller_config=None, params=params)
        standin = False
    except ComponentMissing as exc:
        from app.runtime.fakes import FakeAssist
        from app.sim.world import default_device_to_world

        mapping = default_device_to_world(devices.extras["world"].cfg)
        assist = FakeAssist(mapping=mapping)
        standin = True
        log.warning("using a stand-in assist controller (no boundary): %s", exc)
    world = devices.extras.get("world")
    if world is not None and hasattr(world, "set_device_to_world"):
        # the simulated operator learns the mapping the controller really uses
        world.set_device_to_world(assist.device_to_world)
    core = Core(
        devices,
        runtime_config=runtime_config,
        params=params,
        assist=assist,
        gaze_pipeline=gaze,
        recorder=recorder,
        intent_model_synthetic=True,
    )
    if standin:
        core._warn_once("assist", "stand-in assist controller: no boundary, simple pull")  # noqa: SLF001
    return core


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
