"""The simulated world (simulation): ``SimWorld`` owns the MuJoCo model and data, the
simulated eye and operator and the arm controller; the simulated devices of
:mod:`app.devices` (``type: sim`` per kind) read and drive it through the small methods
under "device interface" below. ``step(dt_s)`` advances physics,
the hand and the eye by one haptic tick, in lockstep with the runtime core.

Frames: world (robot base, metres, z up); device (stylus workspace, metres: x right,
y up, z toward the operator); screen px (operator's screen, origin top-left).
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Callable  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from app.devices.base import GazeSample, RobotCommand, RobotState  # noqa: E402
from app.sim import layout, mjcf_names, robot_spec, scene  # noqa: E402
from app.sim.arm import ArmIK, IKConfig  # noqa: E402
from app.sim.camera import SimDepthCamera  # noqa: E402
from app.sim.config import SimConfig  # noqa: E402
from app.sim.eye import Attention, PanePlacement, SimEye  # noqa: E402
from app.sim.monitor import TrialMonitor  # noqa: E402
from app.sim.operator import (  # noqa: E402
    AffineMap,
    OperatorFeedback,
    SimOperator,
    draw_participant,
)
from app.sim.person import PersonOperator  # noqa: E402

Vec3 = tuple[float, float, float]
DECISION_PERIOD_S = 0.01  # the simulated person decides and plans at 100 Hz
# contacts (surroundings_hit) and the scissors' closing are checked every this many physics
# steps (10 ms at 2 ms): a touch of the arm lasts longer, and it keeps the loop cheap
CONTACT_CHECK_EVERY = 5


class SimWorld:
    """One simulated trial world for ``(task, seed)``; see module docstring."""

    def __init__(
        self,
        task: str,
        *,
        seed: int,
        config: SimConfig,
        device_to_world_for_camera: Callable[[np.ndarray], Callable[[Vec3], Vec3]],
        pane: PanePlacement,
    ) -> None:
        """``device_to_world_for_camera(T_world_camera)``: the controller's
        stylus-to-world mapping for the pose (4x4) of the camera the operator watches --
        this world's camera, the pose the runtime core hands its controller too; the
        simulated operator learns that mapping (a camera-aligned one follows the camera,
        so the operator must be taught it with the same pose). ``pane``: where the camera
        image is drawn on the screen (the gaze pipeline's video pane). The system builds
        both from its one config."""
        self.task = task
        self.cfg = config
        self._device_to_world_for_camera = device_to_world_for_camera
        self.pane = PanePlacement(pane.x_px, pane.y_px, pane.width_px, pane.height_px)
        self.t_s = 0.0
        self.camera: SimDepthCamera | None = None
        self.trial_index = 0
        self.person: PersonOperator | None = None
        self._build(int(seed), t0_s=0.0)
        self.person = PersonOperator(self, self.cfg.person)
        self._monitor_view = CurrentMonitor(self)

    def reset(self, *, seed: int | None = None) -> None:
        """Start a fresh trial world (the runtime core calls this on StartTrial with a
        seed and on ResetTrial): ``seed`` None keeps the layout. The clock ``t_s`` keeps
        running (the core's time is the world's); the camera device stays the same
        object, re-pointed at the new model."""
        self.trial_index += 1
        self._build(self.seed if seed is None else int(seed), t0_s=self.t_s)

    def _build(self, seed: int, *, t0_s: float) -> None:
        task, cfg = self.task, self.cfg
        self.seed = seed
        self.layout = layout.object_layout(task, seed=seed)
        self.model = scene.build_model(task, seed=seed)
        self.model.opt.timestep = cfg.physics_timestep_s
        robot_spec.set_arm_servo_gains(
            self.model,
            natural_freq_rad_s=cfg.arm.servo_natural_freq_rad_s,
            damping_ratio=cfg.arm.servo_damping_ratio,
        )
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        scene.reset_data(m, d)
        # a reset with the same seed is a new trial: new noise, same participant
        rs = [self.seed, self.trial_index]
        self.t0_s = t0_s
        # arm
        self.ik = ArmIK(m, config=IKConfig(damping=cfg.arm.ik_damping_m))
        self.q_des = d.qpos[self.ik.qadr].copy()
        self._dq_ramp = np.zeros(len(self.q_des))  # servo set point ramp, see _arm_control
        self.site_id = self.ik.site_id
        self.n_arm = len(mjcf_names.ARM_JOINTS)
        self.gripper_ids = [
            i
            for i in range(m.nu)
            if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or "").startswith(
                mjcf_names.GRIPPER_ACTUATOR
            )
        ]
        self._grip_open = float(m.actuator_ctrlrange[self.gripper_ids[0], 0])
        self._grip_closed = float(m.actuator_ctrlrange[self.gripper_ids[0], 1])
        if task == "cutting":  # the scissors' blade opens with a larger angle
            self._grip_open, self._grip_closed = self._grip_closed, 0.0
        self.gripper_closed_cmd = False
        self.holding = False
        self._sp = [float(v) for v in d.site_xpos[self.site_id]]  # set point (world, m)
        self._tc = tuple(self._sp)  # last commanded tool position (world, m)
        self._physics_debt_s = 0.0
        self._next_decision_s = t0_s
        self._force = (0.0, 0.0, 0.0)
        d.ctrl[: self.n_arm] = self.q_des
        self._ctrl_arm = d.ctrl[: self.n_arm]  # the arm servos' set points (rad), a view
        d.ctrl[self.gripper_ids] = self._grip_open
        self._ik_every = max(1, round(cfg.arm.ik_period_s / cfg.physics_timestep_s))
        self._max_tool_speed_m_s = cfg.arm.max_tool_speed_m_s  # read every physics step
        self._grasping = task == "grasping"
        self._kv_arm = -m.actuator_biasprm[: self.n_arm, 2].copy()  # servo damping (N m s)
        self._step_count = 0
        self.grasp_active = False
        self.finger_geoms: dict[int, int] = {}
        for g in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            for i in (1, 2, 3):
                if name.endswith((f"c_prox_{i}", f"c_tip_{i}")):
                    self.finger_geoms[g] = i
        # camera, eye, operator
        if self.camera is None:
            self.camera = SimDepthCamera(m, d)
        else:
            self.camera.rebind(m, d)
        participant_id = cfg.participant if cfg.participant is not None else self.seed
        self.participant = draw_participant(cfg.operator, participant_id)
        self.mapping = AffineMap.from_function(
            self._device_to_world_for_camera(self.camera.T_world_camera)
        )
        cam_axis = self.camera.T_world_camera[:3, 2]
        obstacle_top = max(
            (o.pos_world_m[2] + o.half_size_m[2] for o in self.layout.obstacles), default=0.0
        )
        self._reach_start_s = t0_s + cfg.eye.scan_duration_s + cfg.eye.look_ahead_s
        self.operator = SimOperator(
            self.participant,
            task=task,
            target_world_m=self.layout.target_world_m,
            clearance_z_world_m=max(obstacle_top, self.layout.target_world_m[2])
            + cfg.operator.clearance_m,
            camera_axis_world=cam_axis,
            mapping=self.mapping,
            start_world_m=tuple(self._sp),
            reach_start_s=self._reach_start_s,
            rng=np.random.default_rng([*rs, 12]),
        )
        k = self.camera.intrinsics
        self.eye = SimEye(
            cfg.eye,
            cfg.screen,
            (k.width_px, k.height_px),
            lambda p: self.camera.project(p)[:2],
            pane=self.pane,
            rng=np.random.default_rng([*rs, 13]),
            t0_s=t0_s,
        )
        self._obstacle_points = tuple(
            (o.pos_world_m[0], o.pos_world_m[1], o.pos_world_m[2] + o.half_size_m[2])
            for o in self.layout.obstacles
        )
        self.monitor = TrialMonitor(self, cfg.detectors)
        if self.person is not None and self.person.active:
            self.person.rehome(self.operator.x)
        if task == "grasping":
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, mjcf_names.BALL_BODY)
            self._ball_qadr = m.jnt_qposadr[jid]
            self._ball_dadr = m.jnt_dofadr[jid]
            self._hand_bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf_names.HAND_BODY)

    # ---- queries -------------------------------------------------------------------
    def tool_world_m(self) -> Vec3:
        p = self.data.site_xpos[self.site_id]
        return (float(p[0]), float(p[1]), float(p[2]))

    def set_stylus_force(self, force_device_n: Vec3) -> None:
        """The force the stylus renders on the simulated hand (device N), from the next
        step on (SimHaptic.write_force)."""
        self._force = force_device_n

    @property
    def stylus_force_device_n(self) -> Vec3:
        return self._force

    def stylus_device_m(self) -> Vec3:
        """Where the stylus is (device m): the simulated hand's, or the person's."""
        p = self.person
        x = p.stylus_device_m if p is not None and p.active else self.operator.x
        return (float(x[0]), float(x[1]), float(x[2]))

    @property
    def operator_kind(self) -> str:
        """``"simulated"`` (eye and hand) or ``"person"`` (a browser operator)."""
        return self.person.kind if self.person is not None else "simulated"

    def resume_simulated_operator(self, x_device_m: Vec3) -> None:
        """The simulated eye and hand take over again from now (PersonOperator calls
        this): the hand from the stylus position ``x_device_m``, the eye sampling from
        now (no burst for the paused time)."""
        self.operator.resume_from(x_device_m, self.tool_world_m(), self.t_s)
        self._next_decision_s = self.t_s
        self.eye.next_sample_t_s = max(self.eye.next_sample_t_s, self.t_s)

    # ---- stepping ------------------------------------------------------------------
    def _eye_phase(self, t: float) -> str:
        if t - self.t0_s < self.cfg.eye.scan_duration_s:
            return "scan"
        if t < self._reach_start_s:
            return "look_ahead"
        return "approach" if self.operator.final_approach else "reach"

    def _attention(self) -> Attention:
        return Attention(
            target_world_m=self.layout.target_surface_world_m,
            tool_world_m=self.tool_world_m(),
            obstacles_world_m=self._obstacle_points,
        )

    def step(self, dt_s: float) -> None:
        """Advance the operator's hand by ``dt_s`` (one haptic tick), the person's
        decisions at ~100 Hz, physics in whole steps of its timestep, and the eye."""
        m, d = self.model, self.data
        op = self.operator
        person = self.person is not None and self.person.active
        if person:
            # a person operates: the simulated hand and eye pause where they are
            self.t_s += dt_s
            self.person.step(self.t_s, dt_s)
        else:
            op.dynamics(dt_s, self._force)
            self.t_s += dt_s
        if not person and self.t_s + 1e-12 >= self._next_decision_s:
            lifted = False
            if self.task == "grasping" and op.phase == "lifting":
                rest_z = self.layout.ball_center_world_m[2]
                lifted = float(d.qpos[self._ball_qadr + 2]) > rest_z + 0.03
            fb = OperatorFeedback(tool_world_m=self.tool_world_m(), grasped_and_lifted=lifted)
            op.decide(self.t_s, DECISION_PERIOD_S, fb)
            self._next_decision_s += DECISION_PERIOD_S
        ts = m.opt.timestep
        self._physics_debt_s += dt_s
        while self._physics_debt_s >= ts - 1e-9:
            self._physics_debt_s -= ts
            self._arm_control(ts)
            mujoco.mj_step(m, d)
            if self._grasping:
                self._grasp_assist()
            self._step_count += 1
            if self._step_count % CONTACT_CHECK_EVERY == 0:
                self.monitor.check_contacts()
        if not person and self.t_s + 1e-12 >= self.eye.next_sample_t_s:
            self.eye.set_phase(self._eye_phase(self.t_s), self.t_s)
            self.eye.advance(self.t_s, self._attention())

    def _arm_control(self, ts: float) -> None:
        d = self.data
        if not self.holding:
            # move the set point toward the last command at a bounded speed (the arm's
            # own trajectory generator between the ~20 Hz commands); plain floats
            sp, tc = self._sp, self._tc
            ex, ey, ez = tc[0] - sp[0], tc[1] - sp[1], tc[2] - sp[2]
            n = math.sqrt(ex * ex + ey * ey + ez * ez)
            step = self._max_tool_speed_m_s * ts
            if n <= step:
                sp[0], sp[1], sp[2] = tc
            else:
                k = step / n
                sp[0] += ex * k
                sp[1] += ey * k
                sp[2] += ez * k
        if self._step_count % self._ik_every == 0:
            q_new = self.ik.step(self.q_des, np.array(self._sp))
            # velocity feed-forward: the servos' damping then acts on the velocity error
            # (kv (qd_des - qd)), not on the velocity itself, so a moving set point is
            # followed without the lag kv/kp would give
            qd_des = (q_new - self.q_des) / (self._ik_every * ts)
            d.qfrc_applied[self.ik.dadr] = self._kv_arm * qd_des
            # the servos' set point ramps from the last IK solution to this one over the
            # IK period (consistent with that feed-forward velocity): a set point jumping
            # a whole period ahead, plus the velocity, put the tool ~1-2 mm beyond a
            # command it had stopped at
            self._ctrl_arm[:] = self.q_des
            self._dq_ramp = (q_new - self.q_des) / self._ik_every
            self.q_des = q_new
            d.ctrl[self.gripper_ids] = (
                self._grip_closed if self.gripper_closed_cmd else self._grip_open
            )
        self._ctrl_arm += self._dq_ramp  # in place: a view of the data's ctrl

    @property
    def commanded_tool_world_m(self) -> Vec3:
        """The last robot command the arm is going to (world, m; the tool when holding)."""
        return self._tc

    def _grasp_assist(self) -> None:
        """Hold the ball rigidly in the hand once the closed fingers touch it from two
        sides (a simplification: a friction grasp of the Jaco's capsule fingers slips
        in this model); released when the fingers open."""
        d = self.data
        if not self.gripper_closed_cmd:
            self.grasp_active = False
            return
        hb = self._hand_bid
        if not self.grasp_active:
            if self._step_count % 10 or not self.monitor.grasp_is_secure():
                return
            R_h = d.xmat[hb].reshape(3, 3)
            self._rel_pos = R_h.T @ (d.xpos[self.monitor.ball_bid] - d.xpos[hb])
            self.grasp_active = True
        R_h = d.xmat[hb].reshape(3, 3)
        a = self._ball_qadr
        d.qpos[a : a + 3] = d.xpos[hb] + R_h @ self._rel_pos
        d.qvel[self._ball_dadr : self._ball_dadr + 6] = 0.0

    # ---- device interface (app.devices.<kind>.sim, app.devices.sim_controls) -------
    def stylus_state(self) -> tuple[Vec3, Vec3, bool]:
        """Stylus position (device m), velocity (device m/s) and close button: the
        simulated hand's, or the browser operator's virtual stylus."""
        p = self.person
        if p is not None and p.active:
            return tuple(p.stylus_device_m), tuple(p.vel_device_m_s), bool(p.button)
        op = self.operator
        return tuple(op.x), tuple(op.v), bool(op.button)

    def set_hand_force(self, force_device_n: Vec3) -> None:
        """The force the stylus renders on the simulated hand (device N)."""
        self.set_stylus_force(force_device_n)

    def gaze_rate_hz(self) -> float:
        return float(self.cfg.eye.rate_hz)

    def screen_size_px(self) -> tuple[int, int]:
        return int(self.cfg.screen.width_px), int(self.cfg.screen.height_px)

    def drain_gaze_samples(self) -> list[GazeSample]:
        """The simulated eye's samples, or the person's mouse samples (both drained: at
        a switch of operator the older ones come first)."""
        out = self.eye.drain()
        if self.person is not None and self.person.samples:
            out.extend(self.person.drain())
            out.sort(key=lambda g: g.t_s)  # a hand-back: the person's older ones first
        return out

    def robot_state(self) -> RobotState:
        return RobotState(
            t_s=self.t_s,
            tool_pos_world_m=self.tool_world_m(),
            gripper_closed=self.gripper_closed_cmd,
            holding=self.holding,
        )

    def qpos(self) -> np.ndarray:
        """The joint state (a copy), for the console's scene mirror."""
        return self.data.qpos.copy()

    def current_monitor(self) -> CurrentMonitor:
        """The trial monitor of whatever world is current (the same object across
        resets)."""
        return self._monitor_view

    def command_robot(self, cmd: RobotCommand) -> None:
        p = cmd.tool_pos_world_m
        if len(p) != 3 or not all(math.isfinite(v) for v in p):
            raise ValueError(f"robot command must be 3 finite numbers, got {p!r}")
        self.holding = False
        self._tc = (float(p[0]), float(p[1]), float(p[2]))
        self.gripper_closed_cmd = bool(cmd.gripper_closed)

    def hold_robot(self) -> None:
        """Stop where the tool is now (safe state): the set point freezes at the tool."""
        self.holding = True
        self._sp = [float(v) for v in self.data.site_xpos[self.site_id]]
        self._tc = tuple(self._sp)


class CurrentMonitor:
    """The world's current :class:`TrialMonitor`: ``SimWorld.reset`` builds a new one
    for the new model, and whoever holds this (the runtime core) follows it."""

    def __init__(self, world: SimWorld) -> None:
        self._world = world

    def update(self, t_s: float | None = None):
        return self._world.monitor.update(t_s)

    def reset(self, t_s: float) -> None:
        self._world.monitor.reset(t_s)

    def extend_timeout(self, paused_s: float) -> None:
        self._world.monitor.extend_timeout(paused_s)

    @property
    def success(self) -> bool | None:
        """The current trial's verdict (None while undecided); read on every tick of a
        headless trial, so not through ``__getattr__``."""
        return self._world.monitor.success

    def __getattr__(self, name: str):
        return getattr(self._world.monitor, name)


__all__ = ["CurrentMonitor", "SimWorld"]
