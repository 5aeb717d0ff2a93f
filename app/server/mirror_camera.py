"""The simulated camera's image rendered from the scene mirror, for runtimes that give
no camera image of their own (a replay, a core without an offscreen renderer).

Offscreen MuJoCo rendering: ``MUJOCO_GL=egl`` (set by the entry points; Mesa's software
renderer serves on machines without a GPU)."""

from __future__ import annotations

import mujoco
import numpy as np

from app.config.offscreen import release_current_context, render_and_release


class MirrorCameraRenderer:
    """Renders camera 0 of the mirrored model at the mirror's joint state. Rebuilds its
    MuJoCo renderer when the mirror's model changes (a new scene). One thread owns it."""

    def __init__(self, size_px: tuple[int, int]) -> None:
        self.width_px, self.height_px = int(size_px[0]), int(size_px[1])
        self._renderer: mujoco.Renderer | None = None
        self._data: mujoco.MjData | None = None
        self._model: mujoco.MjModel | None = None

    def render(self, model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
        """HxWx3 uint8 RGB of camera 0 with the joints at ``qpos``."""
        if model is not self._model:
            self.close()
            self._model = model
            self._renderer = mujoco.Renderer(model, self.height_px, self.width_px)
            release_current_context()
            self._data = mujoco.MjData(model)
        data = self._data
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        self._renderer.update_scene(data, camera=0)
        return render_and_release(self._renderer)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        self._renderer = self._data = self._model = None
