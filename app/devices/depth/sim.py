"""The simulated RGB-D camera (SIMULATION): the world's MuJoCo camera
(:class:`app.sim.camera.SimDepthCamera`), a :class:`~app.devices.base.DepthCamera`."""

from __future__ import annotations

from typing import Literal

from app.config.base import ConfigModel
from app.devices.entry import require_sim_world


class SimDepthConfig(ConfigModel):
    """The scene's camera (its pose and intrinsics are the scene's)."""

    type: Literal["sim"] = "sim"


def build(cfg: SimDepthConfig, context):
    # The world owns its camera: a new scene seed re-points the same object at the new
    # model, so the device the core holds stays valid across resets.
    return require_sim_world("depth", context).camera
