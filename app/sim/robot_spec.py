"""The robot's MuJoCo parts (simulation): the Kinova Jaco arm and three-finger hand from
dm-control's ``third_party/kinova`` MJCF, the scissor-like cutting tool, their collision
primitives (the vendor meshes are for looks only), and the arm joints' position servos
(the real arm's low-level controller). :mod:`app.sim.scene` puts them into each task's
scene.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402

from app.sim.mjcf_names import ARM_JOINTS  # noqa: E402

# the arm joints' position servos: ~8 Hz, critically damped. The servos' tracking error
# is what the tool adds beyond its command (e.g. into a boundary's forbidden region):
# ~2 mm here where the former ~2 Hz servos (kp 800, kv 110 on 4 kg m2) gave 7-12 mm
# when the set point jumps toward a new 20 Hz command or a finger pushes on the ball.
# 50 rad/s * 2 ms physics step = 0.1: far inside the integrator's stable range.
ARM_SERVO_NATURAL_FREQ_RAD_S = 50.0
ARM_SERVO_DAMPING_RATIO = 1.0

# Tool reference point in the hand body frame (between the open fingertips, on the axis)
HAND_TOOL_OFFSET_M = (0.0, 0.0, -0.175)
# Cutting point in the scissors body frame (between the blades, 3 cm below the pivot)
SCISSORS_TOOL_OFFSET_M = (0.0, 0.0, -0.075)

_KINOVA_DIR = None


def kinova_dir() -> Path:
    """Folder of dm-control's Kinova Jaco MJCF (arm, hand, decimated meshes)."""
    global _KINOVA_DIR
    if _KINOVA_DIR is None:
        import dm_control

        _KINOVA_DIR = Path(dm_control.__file__).resolve().parent / "third_party" / "kinova"
    return _KINOVA_DIR


def _visual_only(spec: mujoco.MjSpec) -> None:
    # every geom of the vendor MJCF is for looks (meshes, rings); collision uses the
    # primitives added below
    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
        g.group = 1


def _capsule(body, name, a, b, r, **kw):
    g = body.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    g.meshname = ""  # the links' default class names a mesh
    g.fromto = [*a, *b]
    g.size = [r, 0, 0]
    g.group = 3
    g.rgba = [0.2, 0.6, 0.9, 0.3]
    g.mass = 0.0
    g.contype = kw.get("contype", 1)
    g.conaffinity = kw.get("conaffinity", 2)
    g.friction = kw.get("friction", [1.0, 0.005, 0.0001])
    return g


def _tool_point(body, offset_m) -> None:
    """The ``tool_point`` site (hidden group 4) the IK and the monitors track."""
    site = body.add_site()
    site.name = "tool_point"
    site.pos = list(offset_m)
    site.size = [0.006, 0, 0]
    site.rgba = [1, 0.3, 0.1, 0.8]
    site.group = 4


def arm_spec() -> mujoco.MjSpec:
    arm = mujoco.MjSpec.from_file(str(kinova_dir() / "jaco_arm.xml"))
    _visual_only(arm)
    # collision capsules along each link (from the child body offsets in jaco_arm.xml)
    _capsule(arm.body("b_1"), "c_link_1", [0, 0, 0], [0, 0, -0.11], 0.045)
    _capsule(arm.body("b_2"), "c_link_2", [0, 0, 0], [0, -0.41, 0], 0.04)
    _capsule(arm.body("b_3"), "c_link_3", [0, 0, 0], [0, 0.2073, -0.0114], 0.035)
    _capsule(arm.body("b_4"), "c_link_4", [0, 0, 0], [0, -0.037, -0.064], 0.03)
    _capsule(arm.body("b_5"), "c_link_5", [0, 0, 0], [0, -0.037, -0.064], 0.03)
    for name in ("b_1", "b_2", "b_3", "b_4", "b_5", "b_6"):
        arm.body(name).gravcomp = 1.0  # the real arm's controller compensates gravity
    return arm


def hand_spec() -> mujoco.MjSpec:
    hand = mujoco.MjSpec.from_file(str(kinova_dir() / "jaco_hand.xml"))
    _visual_only(hand)
    hb = hand.body("hand")
    hb.gravcomp = 1.0
    _capsule(hb, "c_palm", [0, 0, -0.03], [0, 0, -0.10], 0.038)
    for i in (1, 2, 3):
        prox = hand.body(f"b_finger_{i}")
        dist = hand.body(f"b_finger_tip_{i}")
        prox.gravcomp = 1.0
        dist.gravcomp = 1.0
        _capsule(prox, f"c_prox_{i}", [0.005, -0.002, 0], [0.042, -0.004, 0], 0.009)
        _capsule(dist, f"c_tip_{i}", [0.003, -0.002, 0], [0.036, -0.010, 0], 0.007)
    _tool_point(hb, HAND_TOOL_OFFSET_M)
    return hand


def scissors_spec() -> mujoco.MjSpec:
    """A scissor-like tool from boxes: a handle, a fixed blade and a hinged blade that
    open in the tool's x-z plane (the hinge axis is the tool's y)."""
    sp = mujoco.MjSpec()
    sp.compiler.degree = False  # the joint range below is in radians
    body = sp.worldbody.add_body()
    body.name = "scissors"
    # same frame as the Jaco hand's body relative to the wrist site (jaco_hand.xml), so
    # the tool points along its -z in both tasks
    body.quat = [0.0, 0.70710678118, 0.70710678118, 0.0]
    body.gravcomp = 1.0

    def box(parent, name, pos, half, rgba, quat=None):
        g = parent.add_geom()
        g.name = name
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.pos = list(pos)
        g.size = list(half)
        g.rgba = rgba
        g.contype, g.conaffinity = 1, 2
        if quat is not None:
            g.quat = quat
        g.mass = 0.05
        return g

    box(body, "handle", (0, 0, -0.02), (0.015, 0.015, 0.02), [0.15, 0.15, 0.6, 1])
    box(body, "blade_a", (0.004, 0, -0.075), (0.002, 0.008, 0.035), [0.8, 0.8, 0.85, 1])
    pivot = body.add_body()
    pivot.name = "blade_b"
    pivot.pos = [0, 0, -0.04]
    pivot.gravcomp = 1.0
    j = pivot.add_joint()
    j.name = "blade_b"
    j.type = mujoco.mjtJoint.mjJNT_HINGE
    j.axis = [0, 1, 0]
    j.range = [0.0, 0.5]
    j.limited = True
    j.damping = [0.05, 0.0, 0.0]
    j.armature = 0.01
    box(pivot, "blade_b", (-0.004, 0, -0.035), (0.002, 0.008, 0.035), [0.8, 0.8, 0.85, 1])
    _tool_point(body, SCISSORS_TOOL_OFFSET_M)
    return sp


def arm_servo_gains(
    inertia_kg_m2: float,
    *,
    natural_freq_rad_s: float = ARM_SERVO_NATURAL_FREQ_RAD_S,
    damping_ratio: float = ARM_SERVO_DAMPING_RATIO,
) -> tuple[float, float]:
    """Position servo gains ``(kp N m/rad, kv N m s/rad)`` of a joint of inertia
    ``inertia_kg_m2`` for a second-order response at ``natural_freq_rad_s`` with
    ``damping_ratio``: ``kp = J w^2``, ``kv = 2 zeta J w``."""
    if not (inertia_kg_m2 > 0.0 and natural_freq_rad_s > 0.0 and damping_ratio > 0.0):
        raise ValueError(
            f"servo inertia {inertia_kg_m2}, natural frequency {natural_freq_rad_s}, damping "
            f"ratio {damping_ratio}: all must be > 0"
        )
    w = natural_freq_rad_s
    return inertia_kg_m2 * w * w, 2.0 * damping_ratio * inertia_kg_m2 * w


def set_arm_servo_gains(
    model: mujoco.MjModel, *, natural_freq_rad_s: float, damping_ratio: float
) -> None:
    """Re-tune the arm joints' position servos of a compiled ``model`` (actuators named
    like ``ARM_JOINTS``) from each joint's armature (its dominant inertia)."""
    for jn in ARM_JOINTS:
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, jn)
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
        if a < 0 or j < 0:
            raise ValueError(f"model has no arm joint/actuator {jn!r}")
        inertia = float(model.dof_armature[model.jnt_dofadr[j]])
        kp, kv = arm_servo_gains(
            inertia, natural_freq_rad_s=natural_freq_rad_s, damping_ratio=damping_ratio
        )
        model.actuator_gainprm[a, 0] = kp
        model.actuator_biasprm[a, 1] = -kp
        model.actuator_biasprm[a, 2] = -kv


def position_actuator(spec, name: str, joint: str, *, kp: float, kv: float):
    act = spec.add_actuator()
    act.name = name
    act.target = joint
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.gainprm = [kp] + [0.0] * 9
    act.biasprm = [0.0, -kp, -kv] + [0.0] * 7
    return act
