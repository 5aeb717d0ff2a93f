"""Trial success/failure detectors of the simulated tasks (simulation).

Grasping: the hand holds the ball only once its grasp passes a grasp-quality test of the
finger contacts (:meth:`TrialMonitor.grasp_is_secure`), so a grasp off the ball's centre
pushes it instead and can knock it off. Success when the ball is in the hand and raised
``lift_success_m`` above its rest; ``ball_dropped`` when the ball leaves its stand other
than in the hand (its centre falls ``ball_off_stand_m`` below its rest, or it moves
that far sideways, while not held); ``obstacle_disturbed`` when an obstacle moves more than
``obstacle_tolerance_m`` or tilts more than ``obstacle_tilt_tolerance_deg``.

Cutting: the paper strip is a body the scissors can hit and push (it gives on springs
between its posts). Each time the scissors close (the blade crosses
``scissors_closed_rad`` from open) it is an attempt, judged where the cutting point is:
within ``cut_max_offset_m`` of the strip's plane (where the strip is now) and within its
height, the strip is cut there: inside the marked zone is success, elsewhere
``cut_outside_zone``. A close beside the strip (in front of it or behind it: the depth
the operator cannot see) cuts nothing; the operator tries again, unless the strip was
pushed off its place (``strip_pushed``, with the scissors open: shoved along its normal
more than ``strip_push_tolerance_m``, or pressed down on its edge, where a blade came
down on it, more than ``strip_press_tolerance_m``: bent), a failure as the paper's
would have been.
``surroundings_hit`` when the tool or arm touches anything but the strip (the table, the
posts, the objects).

Both: ``timeout`` after ``timeout_s`` of simulated time from the start of the trial.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from app.sim import mjcf_names
from app.sim.config import DetectorConfig


class TrialMonitor:
    """Watches the :class:`~app.sim.world.SimWorld` (the device set's ``sim.trial_monitor``).

    ``update(t_s)`` (the runtime core's call, ~20 Hz) returns None while undecided, else
    ``(success, failure_reason)``; once decided it stays decided. ``check_contacts()``
    runs every few physics steps (the world calls it, every 10 ms of simulated time).
    """

    def __init__(self, world, config: DetectorConfig) -> None:
        self.world = world
        self.cfg = config
        m = world.model
        self.task = world.task
        self.layout = world.layout
        self.success: bool | None = None
        self.failure_reason: str | None = None
        self.decided_t_s: float | None = None
        self.t0_s = float(world.t0_s)  # the timeout counts from here
        self.cuts: list[tuple[float, float, float]] = []  # cutting point at each cut
        self._obstacles = []
        for ob in self.layout.obstacles:
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ob.name)
            self._obstacles.append((bid, np.array(ob.pos_world_m)))
        robot_bodies = set()
        for b in range(m.nbody):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or ""
            if name.startswith(mjcf_names.ARM_PREFIX):
                robot_bodies.add(b)
        self._robot_geom = np.array([m.geom_bodyid[g] in robot_bodies for g in range(m.ngeom)])
        self._contact_hit = False
        if self.task == "grasping":
            self.ball_bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf_names.BALL_BODY)
            self.ball_gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, mjcf_names.BALL_BODY)
            self.ball_rest = np.array(self.layout.ball_center_world_m)
        else:
            self._blade_qadr = m.jnt_qposadr[
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, mjcf_names.SCISSOR_JOINT)
            ]
            self._was_open = True
            self._strip_x_qadr, self._strip_z_qadr = (
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jn)]
                for jn in (mjcf_names.STRIP_JOINT_X, mjcf_names.STRIP_JOINT_Z)
            )
            # the strip is what the scissors are for: touching it is no surroundings hit
            self._robot_geom_or_strip = self._robot_geom.copy()
            self._robot_geom_or_strip[
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, mjcf_names.STRIP_GEOM)
            ] = True

    @property
    def attempts(self) -> int:
        """Closes of the fingers / scissors so far (the simulated operator's and a
        browser operator's presses)."""
        person = getattr(self.world, "person", None)
        return self.world.operator.attempts + (person.attempts if person is not None else 0)

    def reset(self, t_s: float) -> None:
        """A new trial in the same world (StartTrial without a seed): undecided again,
        the timeout counted from ``t_s``."""
        self.success = self.failure_reason = self.decided_t_s = None
        self.cuts.clear()
        self._contact_hit = False
        self.t0_s = float(t_s)

    @property
    def reach_started_t_s(self) -> float:
        return self.world.operator.reach_start_s

    def decide(self, t_s: float, success: bool, reason: str | None) -> None:
        """Record the trial's verdict at ``t_s``; the first verdict stands."""
        if self.success is None:
            self.success, self.failure_reason, self.decided_t_s = success, reason, t_s

    # ---- per physics step -----------------------------------------------------------
    def check_contacts(self) -> None:
        """Every few physics steps: cutting's surroundings_hit and the cut itself."""
        if self.success is not None or self.task != "cutting":
            return
        d = self.world.data
        if d.ncon:
            g = d.contact.geom  # (ncon, 2) geom ids
            r = self._robot_geom_or_strip[g]
            if np.any(r[:, 0] != r[:, 1]):  # robot against the world, the strip aside
                self.decide(self.world.t_s, False, "surroundings_hit")
                return
        angle = float(d.qpos[self._blade_qadr])
        closed = angle < self.cfg.scissors_closed_rad
        # closing blades push the strip toward the fixed one before they cut it: that is
        # the cut, judged below; a push with the scissors open is the strip shoved
        dx, dz = self.strip_displacement_m()
        if (
            self._was_open
            and not self.world.gripper_closed_cmd
            and (
                abs(dx) > self.cfg.strip_push_tolerance_m or -dz > self.cfg.strip_press_tolerance_m
            )
        ):
            self.decide(self.world.t_s, False, "strip_pushed")
            return
        if closed and self._was_open:
            self._judge_cut()
        self._was_open = not closed

    def strip_displacement_m(self) -> tuple[float, float]:
        """How far the strip has been pushed from its place: along its normal (x) and
        down/up (z), world m."""
        q = self.world.data.qpos
        return float(q[self._strip_x_qadr]), float(q[self._strip_z_qadr])

    def _judge_cut(self) -> None:
        lay = self.layout
        p = np.array(self.world.tool_world_m())
        dx, dz = self.strip_displacement_m()
        zb, zt = lay.strip_z_range_world_m
        y0, y1 = lay.strip_y_range_world_m
        at_strip = (
            abs(p[0] - (lay.strip_x_world_m + dx)) <= self.cfg.cut_max_offset_m
            and zb + dz - 0.005 <= p[2] <= zt + dz + 0.01
            and y0 <= p[1] <= y1
        )
        if not at_strip:
            return  # beside the strip: an attempt that cut nothing; the operator retries
        self.cuts.append(tuple(float(v) for v in p))
        if abs(p[1] - lay.zone_center_y_world_m) <= lay.zone_half_width_m:
            self.decide(self.world.t_s, True, None)
        else:
            self.decide(self.world.t_s, False, "cut_outside_zone")

    # ---- ~20 Hz ---------------------------------------------------------------------
    def ball_held(self) -> bool:
        """The ball is in the hand (held by the grasp, or touched by two fingers)."""
        return self.world.grasp_active or self.ball_held_by_contacts()

    def ball_held_by_contacts(self) -> bool:
        """The ball touches at least two of the hand's three fingers."""
        return len(self._finger_contacts()[0]) >= 2

    def grasp_is_secure(self) -> bool:
        """The grasp-quality test the world's grasp hold waits for: at least two fingers
        touch the ball and their contacts surround its centre so that, with the contacts'
        friction, they can hold it (a friction-cone test for a sphere: the mean of the
        unit vectors from the centre to the contacts is at most ``sin(atan(mu))`` long;
        two antipodal contacts give 0, contacts all on one side of the ball nearly 1).
        A grasp off the ball's centre fails it: the fingers push the ball instead."""
        fingers, points, mu = self._finger_contacts()
        if len(fingers) < 2 or not points:
            return False
        c = self.world.data.xpos[self.ball_bid]
        sx = sy = sz = 0.0
        for p in points:
            dx, dy, dz = p[0] - c[0], p[1] - c[1], p[2] - c[2]
            n = math.sqrt(dx * dx + dy * dy + dz * dz)
            if n > 0.0:
                sx, sy, sz = sx + dx / n, sy + dy / n, sz + dz / n
        k = len(points)
        mean = math.sqrt(sx * sx + sy * sy + sz * sz) / k
        return mean <= math.sin(math.atan(mu))

    def _finger_contacts(self) -> tuple[set[int], list[np.ndarray], float]:
        """Fingers touching the ball, the contact points (world m), the least sliding
        friction coefficient among those contacts."""
        w = self.world
        d = w.data
        fingers = w.finger_geoms
        touching: set[int] = set()
        points: list[np.ndarray] = []
        mu = math.inf
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 == self.ball_gid and c.geom2 in fingers:
                touching.add(fingers[c.geom2])
            elif c.geom2 == self.ball_gid and c.geom1 in fingers:
                touching.add(fingers[c.geom1])
            else:
                continue
            points.append(np.array(c.pos))
            mu = min(mu, float(c.friction[0]))
        return touching, points, (mu if math.isfinite(mu) else 0.0)

    def evaluate(self, t_s: float) -> None:
        if self.success is not None:
            return
        d = self.world.data
        cfg = self.cfg
        for bid, p0 in self._obstacles:
            p = d.xpos[bid]
            zaxis_z = d.xmat[bid][8]
            tilt_deg = math.degrees(math.acos(max(-1.0, min(1.0, zaxis_z))))
            if np.linalg.norm(p - p0) > cfg.obstacle_tolerance_m or (
                tilt_deg > cfg.obstacle_tilt_tolerance_deg
            ):
                self.decide(t_s, False, "obstacle_disturbed")
                return
        if self.task == "grasping":
            b = d.xpos[self.ball_bid]
            held = self.ball_held()
            if held and b[2] - self.ball_rest[2] >= cfg.lift_success_m:
                self.decide(t_s, True, None)
                return
            off = b - self.ball_rest
            if not held and (
                off[2] < -cfg.ball_off_stand_m or math.hypot(off[0], off[1]) > cfg.ball_off_stand_m
            ):
                self.decide(t_s, False, "ball_dropped")
                return
        if t_s - self.t0_s >= cfg.timeout_s:
            self.decide(t_s, False, "timeout")

    def update(self, t_s: float | None = None) -> tuple[bool, str | None] | None:
        """Evaluate the detectors; None while undecided, else (success, failure_reason)."""
        self.evaluate(self.world.t_s if t_s is None else float(t_s))
        if self.success is None:
            return None
        return (self.success, self.failure_reason)

    @property
    def time_s(self) -> float | None:
        """Task time: from the start of the reach to the decision (simulated s)."""
        if self.decided_t_s is None:
            return None
        return max(0.0, self.decided_t_s - self.reach_started_t_s)
