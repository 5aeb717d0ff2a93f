"""Names in the MuJoCo model of the task scenes (simulation) that other modules, the
console mirror and the arm controller rely on: bodies, joints, sites, the camera, the
gripper actuators and the home keyframe. :mod:`app.sim.scene` builds the model with
them (and exports them too)."""

from __future__ import annotations

ARM_PREFIX = "arm/"
TOOL_PREFIX = "tool/"
# tool reference point: between the fingertips / the scissors' cutting point
TOOL_SITE = f"{ARM_PREFIX}{TOOL_PREFIX}tool_point"
CAMERA_NAME = "depth_camera"
ARM_JOINTS = tuple(f"{ARM_PREFIX}joint_{i}" for i in range(1, 7))
FINGER_JOINTS = tuple(f"{ARM_PREFIX}{TOOL_PREFIX}finger_{i}" for i in range(1, 4))
SCISSOR_JOINT = f"{ARM_PREFIX}{TOOL_PREFIX}blade_b"
GRIPPER_ACTUATOR = "gripper"
HAND_BODY = f"{ARM_PREFIX}{TOOL_PREFIX}hand"
SCISSORS_BODY = f"{ARM_PREFIX}{TOOL_PREFIX}scissors"
BALL_BODY = "ball"
STAND_BODY = "stand"
STRIP_GEOM = "strip"
STRIP_BODY = "strip"
STRIP_JOINT_X = "strip_x"  # the strip giving along its normal (m)
STRIP_JOINT_Z = "strip_z"  # ... and pressed down on its edge (m)
ZONE_GEOM = "strip_zone"
HOME_KEY = "home"
