"""A fake RGB-D camera: straight down from 1 m over a flat table (tests)."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np
from pydantic import Field

from app.config.base import ConfigModel
from app.devices.base import CameraIntrinsics
from app.devices.connection import Connection
from app.devices.reads import SyncDepthReads


class FakeDepthConfig(ConfigModel):
    type: Literal["fake"] = "fake"
    depth_m: float = Field(1.0, ge=0.0, le=20.0)  # everywhere; 0 = invalid


class FakeCamera(SyncDepthReads, Connection):
    """A camera looking straight down from 1 m above the world origin over a flat table
    at z = 0 (depth 1 m everywhere unless ``depth_m`` is changed; 0 = invalid)."""

    device_name = "fake camera"

    def __init__(self, *, depth_m: float = 1.0) -> None:
        super().__init__()
        self.intrinsics = CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0)
        # camera x right, y down, z forward(= world -z); rows are camera axes in world
        T = np.eye(4)
        T[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
        T[:3, 3] = (0.0, 0.0, 1.0)
        self.T_world_camera = T
        self.depth_m = depth_m

    def reads_now(self) -> float:
        return time.monotonic()  # timeless: a frame is always now

    def depth_patch(self, u_px: float, v_px: float, radius_px: int = 2) -> np.ndarray:
        n = 2 * radius_px + 1
        return np.full((n, n), self.depth_m, dtype=np.float32)

    def read_color(self) -> np.ndarray:
        return np.zeros((self.intrinsics.height_px, self.intrinsics.width_px, 3), np.uint8)

    def read_depth(self) -> np.ndarray:
        k = self.intrinsics
        return np.full((k.height_px, k.width_px), self.depth_m, dtype=np.float32)


def build(cfg: FakeDepthConfig, context) -> FakeCamera:
    return FakeCamera(depth_m=cfg.depth_m)
