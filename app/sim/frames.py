"""The simulated camera's colour image rendered from a joint state (SIMULATION), in the
process that asks for it (the console), from its own MjModel/MjData copy of the scene:
the real-time core never renders."""

from __future__ import annotations

import os

import numpy as np


class SimFrameRenderer:
    """``render(qpos, scene_seed=)``: the camera image of the ``task`` scene laid out
    by ``scene_seed`` (rebuilt when the seed changes: StartTrial(seed) re-lays the world)."""

    def __init__(self, task: str, seed: int) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.task = task
        self.camera = None
        self.seed: int | None = None
        self._rebuild(seed)

    def _rebuild(self, seed: int) -> None:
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

    def render(self, qpos: np.ndarray, *, scene_seed: int | None = None) -> np.ndarray:
        if scene_seed is not None and scene_seed != self.seed:
            self._rebuild(scene_seed)
        n = min(len(qpos), self.model.nq)
        self.data.qpos[:n] = qpos[:n]
        self._mj.mj_forward(self.model, self.data)
        return self.camera.read_color()
