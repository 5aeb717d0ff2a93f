"""Trial success/failure detectors of the simulated tasks (simulation).

Grasping: success when the ball is in the hand and raised ``lift_success_m`` above its
rest; ``ball_dropped`` when the ball leaves its stand other than in the hand (its
centre falls ``ball_off_stand_m`` below its rest, or it moves that far sideways, while
not held); ``obstacle_disturbed`` when an obstacle moves more than
``obstacle_tolerance_m`` or tilts more than ``obstacle_tilt_tolerance_deg``.

Cutting: each time the scissors close (the blade crosses ``scissors_closed_rad`` from
open), the cut is judged where the cutting point is: within ``cut_max_offset_m`` of the
strip's plane and within the strip's height, the strip is cut there: inside the marked
zone is success, elsewhere ``cut_outside_zone``; not at the strip it is a miss (the
operator retries). ``surroundings_hit`` when the tool or arm touches anything but the
strip (the table, the posts, the objects).

Both: ``timeout`` after ``timeout_s`` of simulated time from the start of the trial.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from app.sim import mjcf_names
from app.sim.config import DetectorConfig


class TrialMonitor:
    """Watches the :class:`~app.sim.world.SimWorld` (``extras["trial_monitor"]``).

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

    def extend_timeout(self, paused_s: float) -> None:
        """A paused trial (e-stop): its paused time does not count towards the timeout."""
        self.t0_s += max(0.0, float(paused_s))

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
            r = self._robot_geom[g]
            if np.any(r[:, 0] != r[:, 1]):  # robot against the world (the strip: no collision)
                self.decide(self.world.t_s, False, "surroundings_hit")
                return
        angle = float(d.qpos[self._blade_qadr])
        closed = angle < self.cfg.scissors_closed_rad
        if closed and self._was_open:
            self._judge_cut()
        self._was_open = not closed

    def _judge_cut(self) -> None:
        lay = self.layout
        p = np.array(self.world.tool_world_m())
        zb, zt = lay.strip_z_range_world_m
        y0, y1 = lay.strip_y_range_world_m
        at_strip = (
            abs(p[0] - lay.strip_x_world_m) <= self.cfg.cut_max_offset_m
            and zb - 0.005 <= p[2] <= zt + 0.01
            and y0 <= p[1] <= y1
        )
        if not at_strip:
            return  # a miss: the operator retries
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
        w = self.world
        d = w.data
        fingers = w.finger_geoms
        touching = set()
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 == self.ball_gid and c.geom2 in fingers:
                touching.add(fingers[c.geom2])
            elif c.geom2 == self.ball_gid and c.geom1 in fingers:
                touching.add(fingers[c.geom1])
        return len(touching) >= 2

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
