"""Simulated arm controller: commanded tool position -> joint set points (simulation).

Damped least squares (DLS) inverse kinematics on the tool reference point site, with
the tool's orientation held (pointing down). The IK iterates on its own scratch
``MjData`` (kinematics only), so it never disturbs the physics state; the result is the
set point of the joints' position servos (the arm's low-level controller). The damping
grows near singularities (small manipulability), the step is clamped per call and the
joint set points are clamped to their limits, so the arm stays stable there.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from app.sim.mjcf_names import ARM_JOINTS, TOOL_SITE

# world-frame orientation of the tool site held during the task: site z = world up (the
# fingers / blades point down), site x = world -x (the palm faces the robot base)
R_WORLD_TOOL_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
R_WORLD_TOOL_DOWN[:, 1] = np.cross(R_WORLD_TOOL_DOWN[:, 2], R_WORLD_TOOL_DOWN[:, 0])

# up and to the side: from the camera the parked tool is well away (>150 px) from every
# seed's target in the image, so the end-effector gaze filter never hides a target
HOME_TOOL_WORLD_M = (0.35, 0.25, 0.35)
# an elbow-up, wrist-down guess the IK starts from (rad), found by hand for the Jaco
_HOME_GUESS = (-0.2, 2.8, 4.8, 2.76, 1.36, -3.72)


@dataclass(frozen=True)
class IKConfig:
    """DLS parameters. ``damping`` is lambda (m); ``max_step_rad`` clamps one update."""

    damping: float = 0.02
    max_step_rad: float = 0.15
    orientation_weight_m: float = 0.1  # metres per radian of orientation error
    iterations: int = 1


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a run of consecutive integers, else itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def orientation_error(R_cur: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Rotation error (axis * sin(angle), world frame) to go from R_cur to R_des: the
    skew part of ``R_des R_cur^T`` (equals ``0.5 sum_i cross(R_cur e_i, R_des e_i)``)."""
    E = R_des @ R_cur.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


class ArmIK:
    """DLS IK for the arm's six joints on the tool site (kinematics on scratch data)."""

    def __init__(self, model: mujoco.MjModel, *, config: IKConfig | None = None) -> None:
        self.model = model
        self.config = config or IKConfig()
        self._data = mujoco.MjData(model)
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TOOL_SITE)
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
        self.qadr = np.array([model.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([model.jnt_dofadr[j] for j in jids])
        lim = np.array([model.jnt_limited[j] for j in jids], bool)
        rng = np.array([model.jnt_range[j] for j in jids])
        self.lo = np.where(lim, rng[:, 0], -np.inf)
        self.hi = np.where(lim, rng[:, 1], np.inf)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self.R_des = R_WORLD_TOOL_DOWN.copy()
        # the arm's dofs and qpos entries as slices where they are contiguous (they are
        # in the shipped model): a slice is a view, a fancy index a copy per use
        self._dofs = _as_slice(self.dadr)
        self._qpos = _as_slice(self.qadr)
        self._damping_eye = self.config.damping**2 * np.eye(len(jids))

    def forward(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool site position (world, m) and orientation (3x3) at arm joints ``q_arm``."""
        d = self._data
        d.qpos[self.qadr] = q_arm
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self.site_id].copy(), d.site_xmat[self.site_id].reshape(3, 3).copy()

    def step(self, q_arm: np.ndarray, p_des_world_m: np.ndarray) -> np.ndarray:
        """One (or ``iterations``) DLS update of ``q_arm`` toward the tool at
        ``p_des_world_m`` with orientation ``R_des``; returns new joint angles (rad)."""
        cfg = self.config
        m, d = self.model, self._data
        w = cfg.orientation_weight_m
        dofs, qpos = self._dofs, self._qpos
        q = np.array(q_arm, float)
        for _ in range(cfg.iterations):
            d.qpos[qpos] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            p = d.site_xpos[self.site_id]
            R = d.site_xmat[self.site_id].reshape(3, 3)
            e = np.empty(6)
            np.subtract(p_des_world_m, p, out=e[:3])
            np.multiply(w, orientation_error(R, self.R_des), out=e[3:])
            mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.site_id)
            # Fortran order, as np.vstack of these column-gathered blocks gives: the
            # products below then sum in the same order (bit-identical results)
            J = np.empty((6, len(self.dadr)), order="F")
            J[:3] = self._jacp[:, dofs]
            np.multiply(w, self._jacr[:, dofs], out=J[3:])
            dq = J.T @ np.linalg.solve(J @ J.T + self._damping_eye, e)
            n = np.abs(dq).max()
            if n > cfg.max_step_rad:
                dq *= cfg.max_step_rad / n
            # np.clip's semantics (NaN propagates) without its dispatch overhead
            q = np.minimum(np.maximum(q + dq, self.lo), self.hi)
        return q

    def solve(self, q0: np.ndarray, p_des_world_m, *, iterations: int = 200, tol_m: float = 1e-4):
        """Iterate :meth:`step` to convergence (offline use: home pose, tests)."""
        q = np.array(q0, float)
        p_des = np.asarray(p_des_world_m, float)
        for _ in range(iterations):
            q = self.step(q, p_des)
            p, R = self.forward(q)
            if (
                np.linalg.norm(p - p_des) < tol_m
                and np.linalg.norm(orientation_error(R, self.R_des)) < 1e-3
            ):
                break
        return q


def home_arm_angles(model: mujoco.MjModel) -> np.ndarray:
    """The arm's six joint angles (rad) with the tool at ``HOME_TOOL_WORLD_M``, pointing
    down (joint angles are relative to the model's reference pose, ``qpos0``)."""
    ik = ArmIK(model)
    return ik.solve(np.array(_HOME_GUESS), HOME_TOOL_WORLD_M, iterations=400)
