"""The console's first view of each task scene shows the arm, the tool and the target
(issue #13): each is in front of the view and inside its field, and the cutting strip's
marked zone, painted on the face the scene camera sees, faces the view. Occlusion is
not computed here; the screenshots (scripts/screenshots.py --task cutting) show it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.server.initial_view import initial_view_m
from app.server.scene_mirror import mujoco_camera
from app.sim.layout import camera_side_of_strip, object_layout
from app.sim.mjcf_names import BALL_BODY, HAND_BODY, SCISSORS_BODY, TOOL_SITE, ZONE_GEOM
from app.sim.scene import build_model

# viser's default vertical field of view is 75 deg at 16:10; half of the narrower side,
# with a margin, is the cone every part must be inside
HALF_FIELD_DEG = 30.0


def _posed(task: str, seed: int):
    model = build_model(task, seed=seed)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    return model, data


def _off_axis_deg(position, look_at, point) -> float:
    axis = (look_at - position) / np.linalg.norm(look_at - position)
    to = (point - position) / np.linalg.norm(point - position)
    return float(np.degrees(np.arccos(np.clip(axis @ to, -1.0, 1.0))))


@pytest.mark.parametrize(
    ("task", "seed"), [(t, s) for t in ("cutting", "grasping") for s in range(4)]
)
def test_first_view_holds_the_arm_the_tool_and_the_target(task, seed):
    model, data = _posed(task, seed)
    cam = mujoco_camera(model, data, 0, (640, 480))
    position, look_at = initial_view_m(cam.T_world_camera)
    tool_body = SCISSORS_BODY if task == "cutting" else HAND_BODY
    parts = {
        "arm base": data.xpos[1],  # the arm's first body, on the table at the origin
        "tool": data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, tool_body)],
        "tool point": data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TOOL_SITE)],
    }
    if task == "cutting":
        zone = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, ZONE_GEOM)
        parts["target (marked zone)"] = data.geom_xpos[zone]
        # the zone is painted on the face the scene camera sees; the view must see it too
        lay = object_layout("cutting", seed=seed)
        normal = np.array([camera_side_of_strip(lay.strip_x_world_m), 0.0, 0.0])
        assert (position - data.geom_xpos[zone]) @ normal > 0.05, "the view sees the blank back"
    else:
        ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BALL_BODY)
        parts["target (ball)"] = data.xpos[ball]
    for name, p in parts.items():
        off = _off_axis_deg(position, look_at, np.asarray(p))
        assert off < HALF_FIELD_DEG, f"{task} seed {seed}: {name} {off:.0f} deg off the view axis"
