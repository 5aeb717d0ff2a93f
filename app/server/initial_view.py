"""The console's first view of the scene: where every browser's camera starts."""

from __future__ import annotations

import numpy as np


def initial_view_m(T_world_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The console's first view (position, look-at point; world, m) for a scene camera
    at ``T_world_camera``: 50 deg round from the camera, on its side of the objects, so
    the faces it sees show too (the cutting strip's marked zone is on that face), and far
    enough round that the arm behind them stays in view (from across the table, at 140
    deg, the strip showed its blank back)."""
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    forward = R[:, 2]
    # the point the camera looks at, where its axis meets the table (z = 0) or 0.8 m
    depth = -t[2] / forward[2] if forward[2] < -1e-3 else 0.8
    look_at = t + min(max(depth, 0.3), 2.0) * forward + np.array([0.0, 0.0, 0.05])
    a = np.radians(-50.0)
    rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])
    return look_at + 0.8 * (rz @ (t - look_at)), look_at
