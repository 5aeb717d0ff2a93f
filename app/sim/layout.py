"""Where everything is in the two study tasks' scenes (simulation), before any MuJoCo
model is built: the fixed geometry (SI), the camera's placement, and the seeded layout of
target and obstacles (:func:`object_layout`). The MuJoCo model itself is
:mod:`app.sim.scene`.

World frame: the robot base frame, metres, z up, the table top is z = 0. Everything
random comes from ``seed`` only, so a layout is the same for the same ``(task, seed)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np

TaskName = Literal["grasping", "cutting"]
TASKS: tuple[str, ...] = ("grasping", "cutting")

# ---- fixed geometry (SI) ------------------------------------------------------------
BALL_RADIUS_M = 0.0335  # tennis ball, 6.7 cm
BALL_MASS_KG = 0.058
STAND_TOP_Z_M = 0.10
STAND_RADIUS_M = 0.03
CRADLE_SPHERE_R_M = 0.008
CRADLE_RING_R_M = 0.022
STRIP_BOTTOM_Z_M = 0.10
STRIP_TOP_Z_M = 0.14
STRIP_HALF_LENGTH_M = 0.16
STRIP_HALF_THICKNESS_M = 0.0005
ZONE_HALF_WIDTH_M = 0.02
# Kinect-like camera: fy = 525 px at 480 px -> fovy = 2 atan(240 / 525)
CAMERA_WIDTH_PX = 640
CAMERA_HEIGHT_PX = 480
CAMERA_FY_PX = 525.0
CAMERA_FOVY_DEG = float(np.degrees(2.0 * np.arctan(CAMERA_HEIGHT_PX / 2.0 / CAMERA_FY_PX)))
# Across the table from the arm, looking straight on at the workspace (along -x, 22 deg
# down), as the paper's Kinect looked straight on at the scene: the strip faces it, so
# the depth the operator cannot see is in front of or behind the strip. 1.13 m from the
# middle of the targets' area, which the targets' ranges below keep within 5 deg of the
# optical axis (the camera-aligned stylus's depth axis; checked in the tests).
CAMERA_POS_WORLD_M = (1.55, 0.0, 0.55)
CAMERA_LOOKAT_WORLD_M = (0.50, 0.0, 0.12)
# Where the targets are placed at random (world m): the ball's stand, the strip's plane
# and its marked zone's centre
BALL_X_RANGE_M = (0.44, 0.56)
BALL_Y_RANGE_M = (-0.07, 0.07)
STRIP_X_RANGE_M = (0.44, 0.56)
ZONE_Y_RANGE_M = (-0.06, 0.06)


@dataclass(frozen=True)
class Obstacle:
    """A box obstacle resting on the table (free body), world frame."""

    name: str
    pos_world_m: tuple[float, float, float]  # centre
    half_size_m: tuple[float, float, float]
    yaw_deg: float


@dataclass(frozen=True)
class ObjectLayout:
    """Where everything is for one ``(task, seed)``; world frame, metres.

    ``target_world_m`` is the point the operator aims at: the ball's centre (grasping) or
    the centre of the marked zone on the strip (cutting). ``target_surface_world_m`` is
    the point on the target's visible surface facing the camera (where gaze lands).
    """

    task: str
    seed: int
    target_world_m: tuple[float, float, float]
    target_surface_world_m: tuple[float, float, float]
    obstacles: tuple[Obstacle, ...]
    # grasping
    stand_xy_world_m: tuple[float, float] | None = None
    ball_center_world_m: tuple[float, float, float] | None = None
    # cutting
    strip_x_world_m: float | None = None
    strip_y_range_world_m: tuple[float, float] | None = None
    strip_z_range_world_m: tuple[float, float] | None = None
    zone_center_y_world_m: float | None = None
    zone_half_width_m: float = ZONE_HALF_WIDTH_M
    camera_pos_world_m: tuple[float, float, float] = CAMERA_POS_WORLD_M


def check_task(task: str) -> None:
    if task not in TASKS:
        raise ValueError(f"task {task!r}: expected one of {', '.join(TASKS)}")


def ball_rest_center_z_m() -> float:
    """Height of the ball's centre resting on the stand's three cradle spheres."""
    r = BALL_RADIUS_M + CRADLE_SPHERE_R_M
    return STAND_TOP_Z_M + CRADLE_SPHERE_R_M + float(np.sqrt(r * r - CRADLE_RING_R_M**2))


def camera_side_of_strip(strip_x_world_m: float) -> float:
    """+1 if the camera sees the strip's +x face, else -1 (the zone is marked there)."""
    return 1.0 if CAMERA_POS_WORLD_M[0] >= strip_x_world_m else -1.0


def _towards_camera(p: np.ndarray, dist_m: float) -> np.ndarray:
    d = np.asarray(CAMERA_POS_WORLD_M) - p
    return p + dist_m * d / np.linalg.norm(d)


@lru_cache(maxsize=64)
def object_layout(task: TaskName, *, seed: int) -> ObjectLayout:
    """The task's object layout for ``seed`` (deterministic), world frame."""
    check_task(task)
    rng = np.random.default_rng([int(seed), 0 if task == "grasping" else 1])
    if task == "grasping":
        x = float(rng.uniform(*BALL_X_RANGE_M))
        y = float(rng.uniform(*BALL_Y_RANGE_M))
        ball = np.array([x, y, ball_rest_center_z_m()])
        obstacles = []
        # two or three obstacles around the stand, at 9-13 cm, never all on one side
        n = int(rng.integers(2, 4))
        base_angle = float(rng.uniform(0, 2 * np.pi))
        for i in range(n):
            ang = base_angle + i * 2 * np.pi / n + float(rng.uniform(-0.4, 0.4))
            dist = float(rng.uniform(0.09, 0.13))
            hx, hy = float(rng.uniform(0.015, 0.03)), float(rng.uniform(0.015, 0.03))
            hz = float(rng.uniform(0.05, 0.075))
            obstacles.append(
                Obstacle(
                    name=f"obstacle_{i}",
                    pos_world_m=(x + dist * np.cos(ang), y + dist * np.sin(ang), hz),
                    half_size_m=(hx, hy, hz),
                    yaw_deg=float(rng.uniform(0, 90)),
                )
            )
        surface = _towards_camera(ball, BALL_RADIUS_M)
        return ObjectLayout(
            task=task,
            seed=int(seed),
            target_world_m=tuple(float(v) for v in ball),
            target_surface_world_m=tuple(float(v) for v in surface),
            obstacles=tuple(obstacles),
            stand_xy_world_m=(x, y),
            ball_center_world_m=tuple(float(v) for v in ball),
        )
    x = float(rng.uniform(*STRIP_X_RANGE_M))
    zone_y = float(rng.uniform(*ZONE_Y_RANGE_M))
    zc = 0.5 * (STRIP_BOTTOM_Z_M + STRIP_TOP_Z_M)
    obstacles = []
    # surroundings on the table near the strip: a block in front and one behind it
    for i, side in enumerate((-1.0, 1.0)):
        oy = float(rng.uniform(-0.12, 0.12))
        hz = float(rng.uniform(0.03, 0.05))
        obstacles.append(
            Obstacle(
                name=f"obstacle_{i}",
                pos_world_m=(x + side * float(rng.uniform(0.07, 0.10)), oy, hz),
                half_size_m=(0.02, 0.025, hz),
                yaw_deg=float(rng.uniform(0, 90)),
            )
        )
    target = np.array([x, zone_y, zc])
    side = camera_side_of_strip(x)
    surface = np.array([x + side * 3 * STRIP_HALF_THICKNESS_M, zone_y, zc])
    return ObjectLayout(
        task=task,
        seed=int(seed),
        target_world_m=tuple(float(v) for v in target),
        target_surface_world_m=tuple(float(v) for v in surface),
        obstacles=tuple(obstacles),
        strip_x_world_m=x,
        strip_y_range_world_m=(-STRIP_HALF_LENGTH_M, STRIP_HALF_LENGTH_M),
        strip_z_range_world_m=(STRIP_BOTTOM_Z_M, STRIP_TOP_Z_M),
        zone_center_y_world_m=zone_y,
    )
