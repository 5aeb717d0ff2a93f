"""MuJoCo scenes of the two study tasks (simulation).

The world frame is the robot base frame: metres, z up, origin at the arm's base on the
table top (the table surface is the plane z = 0). The Kinova Jaco arm comes from
dm-control's ``third_party/kinova`` MJCF; its meshes are kept for looks only (contype 0)
and collision uses primitives (capsules, boxes) so that the physics stays fast.

* ``grasping``: the three-finger Jaco hand; a tennis ball (6.7 cm) cradled on a stand,
  obstacles (free bodies) around it.
* ``cutting``: a scissor-like tool built from boxes in place of the hand; a paper strip
  held between two posts, with a marked zone, and a few surrounding objects.

Everything random (the target's place, the obstacles) comes from ``seed`` only, so a
model is the same for the same ``(task, seed)``. :func:`app.sim.layout.object_layout`
gives the layout without building the model (the console and the trial monitor use it);
the fixed geometry and the camera's placement are there too. The robot's parts (arm,
hand, scissors, collision primitives, joint servos) are :mod:`app.sim.robot_spec`'s.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from functools import lru_cache  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from app.sim.layout import (  # noqa: E402
    BALL_MASS_KG,
    BALL_RADIUS_M,
    CAMERA_FOVY_DEG,
    CAMERA_HEIGHT_PX,
    CAMERA_LOOKAT_WORLD_M,
    CAMERA_POS_WORLD_M,
    CAMERA_WIDTH_PX,
    CRADLE_RING_R_M,
    CRADLE_SPHERE_R_M,
    STAND_RADIUS_M,
    STAND_TOP_Z_M,
    STRIP_HALF_LENGTH_M,
    STRIP_HALF_THICKNESS_M,
    ZONE_HALF_WIDTH_M,
    TaskName,
    camera_side_of_strip,
    check_task,
    object_layout,
)

# ---- names other modules (and the console mirror) rely on: app.sim.mjcf_names ------
from app.sim.mjcf_names import (  # noqa: E402
    ARM_JOINTS,
    ARM_PREFIX,
    BALL_BODY,
    CAMERA_NAME,
    FINGER_JOINTS,
    GRIPPER_ACTUATOR,
    HOME_KEY,
    SCISSOR_JOINT,
    STAND_BODY,
    STRIP_BODY,
    STRIP_GEOM,
    STRIP_JOINT_X,
    STRIP_JOINT_Z,
    TOOL_PREFIX,
    ZONE_GEOM,
)
from app.sim.robot_spec import (  # noqa: E402
    arm_servo_gains,
    arm_spec,
    hand_spec,
    position_actuator,
    scissors_spec,
)

# The paper strip (a few grams): a taut strip gives ~1 cm to 0.05 N pushed on its face,
# ~1 cm to 0.3 N pressed on its edge; damped well below critical
STRIP_MASS_KG = 0.004
STRIP_STIFFNESS_X_N_PER_M = 5.0
STRIP_STIFFNESS_Z_N_PER_M = 30.0
STRIP_DAMPING_N_S_PER_M = 0.1


def _quat_yaw(yaw_deg: float) -> list[float]:
    a = np.radians(yaw_deg) / 2.0
    return [float(np.cos(a)), 0.0, 0.0, float(np.sin(a))]


def _camera_quat(pos, lookat) -> list[float]:
    """MuJoCo camera orientation (camera looks along its -z, y up) towards ``lookat``."""
    pos = np.asarray(pos, float)
    fwd = np.asarray(lookat, float) - pos
    fwd /= np.linalg.norm(fwd)
    z = -fwd
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    mat = np.stack([x, y, z], axis=1)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, mat.reshape(-1))
    return [float(v) for v in q]


# collision bits: 1 = robot, 2 = world objects. Robot geoms collide with world objects
# but not with each other (the links' capsules overlap at the joints).
_ROBOT = dict(contype=1, conaffinity=2)
_WORLD = dict(contype=2, conaffinity=3)
# the paper strip (bit 4) meets the robot only: not the posts it is held between
_STRIP = dict(contype=4, conaffinity=1)


def build_spec(task: TaskName, *, seed: int) -> mujoco.MjSpec:
    """The uncompiled scene (MjSpec) of ``task`` for ``seed``."""
    check_task(task)
    layout = object_layout(task, seed=seed)
    spec = mujoco.MjSpec()
    spec.modelname = f"gazeguide_{task}_seed{seed}"
    spec.option.timestep = 0.001
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.noslip_iterations = 0
    spec.visual.global_.offwidth = CAMERA_WIDTH_PX
    spec.visual.global_.offheight = CAMERA_HEIGHT_PX
    spec.visual.quality.shadowsize = 0
    wb = spec.worldbody

    light = wb.add_light()
    light.pos = [0.5, 0.0, 1.5]
    light.dir = [0.0, 0.0, -1.0]
    light.castshadow = False
    light.diffuse = [0.8, 0.8, 0.8]

    floor = wb.add_geom()
    floor.name = "table"
    floor.type = mujoco.mjtGeom.mjGEOM_BOX
    floor.pos = [0.45, 0.0, -0.02]
    floor.size = [0.75, 0.6, 0.02]
    floor.rgba = [0.55, 0.45, 0.35, 1]
    floor.contype, floor.conaffinity = _WORLD["contype"], _WORLD["conaffinity"]

    cam = wb.add_camera()
    cam.name = CAMERA_NAME
    cam.pos = list(CAMERA_POS_WORLD_M)
    cam.quat = _camera_quat(CAMERA_POS_WORLD_M, CAMERA_LOOKAT_WORLD_M)
    cam.fovy = CAMERA_FOVY_DEG

    for ob in layout.obstacles:
        b = wb.add_body()
        b.name = ob.name
        b.pos = list(ob.pos_world_m)
        b.quat = _quat_yaw(ob.yaw_deg)
        b.add_freejoint().name = ob.name
        g = b.add_geom()
        g.name = ob.name
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = list(ob.half_size_m)
        g.rgba = [0.3, 0.55, 0.3, 1]
        g.density = 400.0
        g.contype, g.conaffinity = _WORLD["contype"], _WORLD["conaffinity"]

    if task == "grasping":
        sx, sy = layout.stand_xy_world_m
        stand = wb.add_body()
        stand.name = STAND_BODY
        stand.pos = [sx, sy, 0.0]
        g = stand.add_geom()
        g.name = "stand"
        g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        g.pos = [0, 0, STAND_TOP_Z_M / 2]
        g.size = [STAND_RADIUS_M, STAND_TOP_Z_M / 2, 0]
        g.rgba = [0.6, 0.6, 0.65, 1]
        g.contype, g.conaffinity = _WORLD["contype"], _WORLD["conaffinity"]
        for k in range(3):
            a = 2 * np.pi * k / 3
            c = stand.add_geom()
            c.name = f"cradle_{k}"
            c.type = mujoco.mjtGeom.mjGEOM_SPHERE
            c.size = [CRADLE_SPHERE_R_M, 0, 0]
            c.pos = [
                CRADLE_RING_R_M * np.cos(a),
                CRADLE_RING_R_M * np.sin(a),
                STAND_TOP_Z_M + CRADLE_SPHERE_R_M,
            ]
            c.rgba = [0.5, 0.5, 0.55, 1]
            c.contype, c.conaffinity = _WORLD["contype"], _WORLD["conaffinity"]
        ball = wb.add_body()
        ball.name = BALL_BODY
        ball.pos = list(layout.ball_center_world_m)
        ball.add_freejoint().name = BALL_BODY
        g = ball.add_geom()
        g.name = BALL_BODY
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
        g.size = [BALL_RADIUS_M, 0, 0]
        g.mass = BALL_MASS_KG
        g.rgba = [0.85, 0.95, 0.2, 1]
        g.friction = [1.2, 0.01, 0.001]
        g.contype, g.conaffinity = _WORLD["contype"], _WORLD["conaffinity"]
    else:
        x = layout.strip_x_world_m
        zb, zt = layout.strip_z_range_world_m
        for k, py in enumerate((-STRIP_HALF_LENGTH_M - 0.01, STRIP_HALF_LENGTH_M + 0.01)):
            p = wb.add_geom()
            p.name = f"post_{k}"
            p.type = mujoco.mjtGeom.mjGEOM_BOX
            p.pos = [x, py, (zt + 0.01) / 2]
            p.size = [0.01, 0.01, (zt + 0.01) / 2]
            p.rgba = [0.4, 0.3, 0.25, 1]
            p.contype, p.conaffinity = _WORLD["contype"], _WORLD["conaffinity"]
        # The paper strip is a body the scissors can hit and push: held between the
        # posts, it gives along its normal (x) and, pressed on its edge, down (z), on
        # springs (a taut strip; a strip pressed on its edge buckles); its limits stop
        # it. It collides with the robot only (not with the posts it is held by).
        sb = wb.add_body()
        sb.name = STRIP_BODY
        sb.pos = [x, 0.0, 0.5 * (zb + zt)]
        sb.gravcomp = 1.0  # held by the posts
        for jn, axis, k, rng in (
            (STRIP_JOINT_X, [1.0, 0.0, 0.0], STRIP_STIFFNESS_X_N_PER_M, (-0.04, 0.04)),
            (STRIP_JOINT_Z, [0.0, 0.0, 1.0], STRIP_STIFFNESS_Z_N_PER_M, (-0.03, 0.01)),
        ):
            j = sb.add_joint()
            j.name = jn
            j.type = mujoco.mjtJoint.mjJNT_SLIDE
            j.axis = axis
            j.stiffness = [k, 0.0, 0.0]
            j.damping = [STRIP_DAMPING_N_S_PER_M, 0.0, 0.0]
            j.range = list(rng)
            j.limited = True
            j.armature = 0.002
        s = sb.add_geom()
        s.name = STRIP_GEOM
        s.type = mujoco.mjtGeom.mjGEOM_BOX
        s.size = [STRIP_HALF_THICKNESS_M, STRIP_HALF_LENGTH_M, 0.5 * (zt - zb)]
        s.mass = STRIP_MASS_KG
        s.rgba = [0.97, 0.97, 0.95, 1]
        s.friction = [0.4, 0.005, 0.0001]
        s.contype, s.conaffinity = _STRIP["contype"], _STRIP["conaffinity"]
        z = sb.add_geom()
        z.name = ZONE_GEOM
        z.type = mujoco.mjtGeom.mjGEOM_BOX
        side = camera_side_of_strip(x)
        z.pos = [side * 2 * STRIP_HALF_THICKNESS_M, layout.zone_center_y_world_m, 0.0]
        z.size = [STRIP_HALF_THICKNESS_M, ZONE_HALF_WIDTH_M, 0.5 * (zt - zb)]
        z.rgba = [0.9, 0.15, 0.15, 1]
        z.contype, z.conaffinity = 0, 0
        z.mass = 0.0

    # the arm, on the table at the world origin, with the tool at its wrist site
    arm = arm_spec()
    tool = hand_spec() if task == "grasping" else scissors_spec()
    arm.attach(tool, prefix=TOOL_PREFIX, site=arm.site("wristsite"))
    frame = wb.add_frame()
    frame.pos = [0.0, 0.0, 0.0]
    spec.attach(arm, prefix=ARM_PREFIX, frame=frame)

    # joint position servos (the real arm's low-level controller): gains from the joints'
    # armature (4 and 2 kg m2 in jaco_arm.xml), see arm_servo_gains; the IK in arm.py
    # turns the commanded tool position into their set points
    for jn in ARM_JOINTS:
        j_kg_m2 = 4.0 if jn[-1] in "123" else 2.0
        kp, kv = arm_servo_gains(j_kg_m2)
        position_actuator(spec, jn, jn, kp=kp, kv=kv)
    if task == "grasping":
        for i, jn in enumerate(FINGER_JOINTS, start=1):
            a = position_actuator(spec, f"{GRIPPER_ACTUATOR}_{i}", jn, kp=4.0, kv=0.3)
            a.ctrlrange = [0.15, 1.35]
    else:
        a = position_actuator(spec, f"{GRIPPER_ACTUATOR}_1", SCISSOR_JOINT, kp=2.0, kv=0.05)
        a.ctrlrange = [0.0, 0.5]
    return spec


def build_model(task: TaskName, *, seed: int) -> mujoco.MjModel:
    """Compile the scene of ``task`` for ``seed`` (deterministic per ``(task, seed)``).

    Names: arm joints ``ARM_JOINTS``, the tool reference point site ``TOOL_SITE``, the
    camera ``CAMERA_NAME``, the gripper actuators ``gripper_<i>`` (grasping: one per
    finger; cutting: the hinged blade). The keyframe ``HOME_KEY`` holds the start pose
    (tool above the workspace, pointing down); :func:`reset_data` puts data there.
    """
    spec = build_spec(task, seed=seed)
    model = spec.compile()
    qpos = model.qpos0.copy()
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    qpos[[model.jnt_qposadr[j] for j in jids]] = home_arm_qpos(task)
    key = spec.add_key()
    key.name = HOME_KEY
    key.qpos = qpos.tolist()
    key.ctrl = _home_ctrl(model, qpos).tolist()
    return spec.compile()


def _home_ctrl(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    ctrl = np.zeros(model.nu)
    for i in range(model.nu):
        j = model.actuator_trnid[i, 0]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or ""
        if name.startswith(GRIPPER_ACTUATOR):
            # open: fingers at their lower limit, the scissors' blade at its upper one
            lo, hi = model.actuator_ctrlrange[i]
            ctrl[i] = (
                lo
                if "finger" in (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or "")
                else hi
            )
        else:
            ctrl[i] = qpos[model.jnt_qposadr[j]]
    return ctrl


def reset_data(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Reset ``data`` to the home keyframe and run forward kinematics."""
    kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    mujoco.mj_resetDataKeyframe(model, data, kid)
    mujoco.mj_forward(model, data)


@lru_cache(maxsize=4)
def home_arm_qpos(task: TaskName) -> tuple[float, ...]:
    """The arm's six joint angles (rad) at home for ``task`` (same for every seed)."""
    from app.sim.arm import home_arm_angles

    model = build_spec(task, seed=0).compile()
    return tuple(float(v) for v in home_arm_angles(model))
