"""The stylus workspace onto the robot's (``controller.workspace``).

Pairs of points: the stylus position (device frame, m) and where the robot's tool is
when the operator puts the stylus there (world, m), e.g. the operator touching the
tool's positions as the arm visits a few set points, or the corners of both boxes.
The model is the controller's: ``p_world = R (scale * (p_device - device_center)) +
world_center`` with a rotation ``R``, a per-axis ``scale`` and ``device_center`` kept
(the device's own centre). Fitted by alternating Kabsch (rotation) and per-axis least
squares (scale, centre); the RMS residual (m) is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WorkspaceFit:
    R_world_device: np.ndarray
    scale: np.ndarray
    world_center_m: np.ndarray
    rms_m: float
    points: int

    def as_config(self) -> dict[str, list]:
        """The ``controller.workspace`` keys it sets."""
        return {
            "R_world_device": [[float(v) for v in row] for row in self.R_world_device],
            "scale": [float(v) for v in self.scale],
            "world_center_m": [float(v) for v in self.world_center_m],
        }


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation R minimising |R a_i - b_i| (both centred)."""
    U, _, Vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(U @ Vt))
    return U @ np.diag([1.0, 1.0, d]) @ Vt


def fit_workspace(
    device_m: np.ndarray,
    world_m: np.ndarray,
    *,
    device_center_m=(0.0, 0.0, 0.0),
    iterations: int = 50,
) -> WorkspaceFit:
    """Fit R, per-axis scale and world centre from N >= 4 non-coplanar pairs."""
    dev = np.asarray(device_m, dtype=float).reshape(-1, 3)
    wld = np.asarray(world_m, dtype=float).reshape(-1, 3)
    if dev.shape != wld.shape:
        raise ValueError(f"{len(dev)} stylus points but {len(wld)} robot points")
    if len(dev) < 4 or not (np.all(np.isfinite(dev)) and np.all(np.isfinite(wld))):
        raise ValueError("need at least 4 finite point pairs")
    dc = dev - dev.mean(axis=0)
    if np.linalg.matrix_rank(dc, tol=1e-6) < 3:
        raise ValueError("the stylus points are coplanar: add one off the plane")
    wc = wld - wld.mean(axis=0)
    scale = np.full(3, np.sqrt((wc**2).sum() / (dc**2).sum()))
    R = np.eye(3)
    for _ in range(iterations):
        R = _kabsch(dc * scale, wc)
        local = wc @ R  # R^T (world - mean), rows
        scale = np.array(
            [
                max(1e-9, float(local[:, i] @ dc[:, i]) / float(dc[:, i] @ dc[:, i]))
                for i in range(3)
            ]
        )
    center_dev = np.asarray(device_center_m, dtype=float)
    world_center = wld.mean(axis=0) - R @ (scale * (dev.mean(axis=0) - center_dev))
    pred = (R @ (scale * (dev - center_dev)).T).T + world_center
    rms = float(np.sqrt(np.mean(np.sum((pred - wld) ** 2, axis=1))))
    return WorkspaceFit(R, scale, world_center, rms, len(dev))
