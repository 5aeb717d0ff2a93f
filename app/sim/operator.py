"""The simulated operator's hand holding the stylus (simulation).

A person looks at the video, believes the target is somewhere (the depth along the
camera's optical axis is what the video does not show, so the belief is off along it
by a per-attempt error), and moves the hand there:

* the hand is a mass-spring-damper in the device frame: ``m a = k (x_eq - x) - c v + F``,
  ``F`` the haptic force; so guidance pulls it and the boundary pushes it;
* the equilibrium ``x_eq`` moves at the participant's reach speed along waypoints (up
  to a clearance height over the obstacles, over the believed target, down to it),
  feed-forward through the participant's idea of the device-to-world mapping, plus a
  visual correction of the error the person can see (the image-plane part of
  target - tool; the depth part is not corrected, it is not visible);
* it closes (the stylus button) when it believes it has arrived and has dwelt there;
  each close is an attempt; after a miss it opens, re-estimates (the error shrinks)
  and retries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.sim.config import OperatorPopulation


@dataclass(frozen=True)
class Participant:
    """One simulated participant's parameters (drawn from a population)."""

    participant_id: int
    depth_error_sd_m: float
    depth_bias_m: float
    lateral_error_sd_m: float
    hand_stiffness_n_per_m: float
    hand_mass_kg: float
    hand_damping_ratio: float
    reach_speed_m_s: float
    arrive_tolerance_m: float
    dwell_s: float
    correction_gain_per_s: float
    retry_error_shrink: float


def draw_participant(pop: OperatorPopulation, participant_id: int) -> Participant:
    """Participant ``participant_id`` of the population (deterministic per id)."""
    rng = np.random.default_rng([int(participant_id), 7])

    def g(pair, lo, hi):
        m, sd = pair
        return float(np.clip(rng.normal(m, sd), lo, hi))

    return Participant(
        participant_id=int(participant_id),
        depth_error_sd_m=g(pop.depth_error_sd_m, 0.0, 0.1),
        depth_bias_m=g(pop.depth_bias_m, -0.05, 0.05),
        lateral_error_sd_m=g(pop.lateral_error_sd_m, 0.0, 0.03),
        hand_stiffness_n_per_m=g(pop.hand_stiffness_n_per_m, 20.0, 200.0),
        hand_mass_kg=g(pop.hand_mass_kg, 0.1, 0.6),
        hand_damping_ratio=g(pop.hand_damping_ratio, 0.4, 1.5),
        reach_speed_m_s=g(pop.reach_speed_m_s, 0.02, 0.15),
        arrive_tolerance_m=g(pop.arrive_tolerance_m, 0.003, 0.02),
        dwell_s=g(pop.dwell_s, 0.1, 1.0),
        correction_gain_per_s=g(pop.correction_gain_per_s, 0.3, 4.0),
        retry_error_shrink=g(pop.retry_error_shrink, 0.2, 0.9),
    )


@dataclass(frozen=True)
class AffineMap:
    """``p_world = A p_device + b`` (the participant's idea of the mapping)."""

    A: np.ndarray
    b: np.ndarray

    @classmethod
    def from_function(cls, device_to_world) -> AffineMap:
        """Estimate from a device->world function (as a person learns it by moving)."""
        b = np.asarray(device_to_world((0.0, 0.0, 0.0)), float)
        cols = []
        h = 0.01
        for i in range(3):
            e = [0.0, 0.0, 0.0]
            e[i] = h
            cols.append((np.asarray(device_to_world(tuple(e)), float) - b) / h)
        return cls(A=np.stack(cols, axis=1), b=b)

    def to_device(self, p_world_m) -> np.ndarray:
        return np.linalg.solve(self.A, np.asarray(p_world_m, float) - self.b)

    def vec_to_device(self, v_world) -> np.ndarray:
        return np.linalg.solve(self.A, np.asarray(v_world, float))


@dataclass(frozen=True)
class OperatorFeedback:
    """What the person sees each tick (world frame, metres)."""

    tool_world_m: tuple[float, float, float]
    grasped_and_lifted: bool = False  # the ball came up with the hand


class SimOperator:
    """The operator's hand and decisions. All positions of the hand in the device frame."""

    def __init__(
        self,
        participant: Participant,
        *,
        task: str,
        target_world_m: tuple[float, float, float],
        clearance_z_world_m: float,
        camera_axis_world: np.ndarray,
        mapping: AffineMap,
        start_world_m: tuple[float, float, float],
        reach_start_s: float,
        rng: np.random.Generator,
    ) -> None:
        self.p = participant
        self.task = task
        self.target = np.asarray(target_world_m, float)
        self.clear_z = float(clearance_z_world_m)
        ax = np.asarray(camera_axis_world, float)
        self.cam_axis = ax / np.linalg.norm(ax)
        self.mapping = mapping
        self.rng = rng
        self.reach_start_s = float(reach_start_s)
        # hand state as plain floats: the dynamics run every haptic tick
        self.x = [float(v) for v in mapping.to_device(start_world_m)]
        self.v = [0.0, 0.0, 0.0]
        self.ff = np.array(self.x)  # feed-forward equilibrium (device)
        self.corr = np.zeros(3)  # visual correction (device)
        self.button = False
        self.phase = "wait"
        self.phase_t0 = 0.0
        self.attempts = 0
        self.depth_errors_at_close_m: list[float] = []
        self.tool_at_close_world_m: list[tuple[float, float, float]] = []
        self._err_scale = 1.0
        self._belief = self._new_belief()
        self._waypoints: list[np.ndarray] = []
        self._wp = 0
        self._arrived_since: float | None = None
        k, m, z = (
            participant.hand_stiffness_n_per_m,
            participant.hand_mass_kg,
            participant.hand_damping_ratio,
        )
        self._k, self._m, self._c = k, m, 2.0 * z * math.sqrt(k * m)
        self._xeq = tuple(self.x)
        self._goal_key: tuple[float, float, float] | None = None  # _move_ff's waypoint
        self._goal = np.zeros(3)

    # ---- belief ----------------------------------------------------------------------
    def _new_belief(self) -> np.ndarray:
        p = self.p
        depth = self._err_scale * float(self.rng.normal(p.depth_bias_m, p.depth_error_sd_m))
        lat = self.rng.normal(0.0, self._err_scale * p.lateral_error_sd_m, 3)
        lat -= self.cam_axis * float(lat @ self.cam_axis)
        return self.target + depth * self.cam_axis + lat

    @property
    def final_approach(self) -> bool:
        """Descending onto the believed target, closing or lifting (eyes stay on it)."""
        if self.phase in ("closing", "lifting"):
            return True
        return self.phase == "reach" and self._wp == len(self._waypoints) - 1

    @property
    def belief_world_m(self) -> np.ndarray:
        return self._belief.copy()

    def _plan(self, start_world: np.ndarray) -> None:
        b = self._belief
        over = np.array([b[0], b[1], max(self.clear_z, b[2] + 0.04)])
        wps = []
        if start_world[2] < over[2] - 0.01:
            wps.append(np.array([start_world[0], start_world[1], over[2]]))
        wps += [over, b.copy()]
        self._waypoints, self._wp = wps, 0
        self._arrived_since = None

    def _set_phase(self, phase: str, t_s: float) -> None:
        self.phase, self.phase_t0 = phase, t_s

    # ---- decisions (~100 Hz) and dynamics (every tick) -------------------------------
    def decide(self, t_s: float, dt_s: float, fb: OperatorFeedback) -> None:
        """The person's decisions and the equilibrium's motion over the last ``dt_s``."""
        tool = np.asarray(fb.tool_world_m, float)
        if self.phase == "wait":
            if t_s >= self.reach_start_s:
                self._plan(tool)
                self._set_phase("reach", t_s)
        elif self.phase == "reach":
            self._servo(t_s, dt_s, tool)
        elif self.phase == "closing":
            if t_s - self.phase_t0 > 0.6:
                if self.task == "grasping":
                    lift = self._belief + np.array([0.0, 0.0, 0.12])
                    self._waypoints, self._wp = [lift], 0
                    self._set_phase("lifting", t_s)
                else:
                    self._retry(t_s, tool)  # still running: the cut missed the strip
        elif self.phase == "lifting":
            self._move_ff(dt_s, self._waypoints[0])
            if fb.grasped_and_lifted:
                pass  # keep holding; the monitor ends the trial
            elif t_s - self.phase_t0 > 2.5:
                self._retry(t_s, tool)
        x_eq = self.ff + self.corr
        self._xeq = (float(x_eq[0]), float(x_eq[1]), float(x_eq[2]))

    def _retry(self, t_s: float, tool: np.ndarray) -> None:
        self.button = False
        self._err_scale *= self.p.retry_error_shrink
        self._belief = self._new_belief()
        self.corr[:] = 0.0
        self._plan(tool + np.array([0.0, 0.0, 0.0]))
        # back up a little first so the open fingers / blades clear the object
        up = tool + np.array([0.0, 0.0, 0.05])
        self._waypoints.insert(0, up)
        self._set_phase("reach", t_s)

    def _move_ff(self, dt_s: float, wp_world: np.ndarray) -> float:
        # the waypoint stays for many decisions (100 Hz): its device point is kept
        key = (float(wp_world[0]), float(wp_world[1]), float(wp_world[2]))
        if self._goal_key != key:
            self._goal_key, self._goal = key, self.mapping.to_device(wp_world)
        goal = self._goal
        d = goal - self.ff
        n = float(np.linalg.norm(d))
        step = self.p.reach_speed_m_s * dt_s
        if n > step:
            self.ff += d * (step / n)
        else:
            self.ff = goal.copy()
        return n

    def _servo(self, t_s: float, dt_s: float, tool: np.ndarray) -> None:
        wp = self._waypoints[self._wp]
        final = self._wp == len(self._waypoints) - 1
        remaining = self._move_ff(dt_s, wp)
        err = wp - tool
        err_seen = err - self.cam_axis * float(err @ self.cam_axis)  # image-plane part
        if final:
            # visual correction: integrate the error the person can see
            self.corr += self.p.correction_gain_per_s * dt_s * self.mapping.vec_to_device(err_seen)
            lim = 0.03
            n = float(np.linalg.norm(self.corr))
            if n > lim:
                self.corr *= lim / n
        tol = self.p.arrive_tolerance_m
        if not final:
            if remaining < 1e-4 and float(np.linalg.norm(err)) < 4 * tol:
                self._wp += 1
            return
        arrived = (
            remaining < 1e-4
            and float(np.linalg.norm(err_seen)) < tol
            and math.sqrt(self.v[0] ** 2 + self.v[1] ** 2 + self.v[2] ** 2) < 0.02
        )
        if arrived:
            if self._arrived_since is None:
                self._arrived_since = t_s
            elif t_s - self._arrived_since >= self.p.dwell_s:
                self._close(t_s, tool)
        else:
            self._arrived_since = None

    def _close(self, t_s: float, tool: np.ndarray) -> None:
        self.button = True
        self.attempts += 1
        e = tool - self.target
        self.depth_errors_at_close_m.append(float(e @ self.cam_axis))
        self.tool_at_close_world_m.append(tuple(float(v) for v in tool))
        self._set_phase("closing", t_s)

    def resume_from(self, x_device_m, tool_world_m, t_s: float) -> None:
        """Take the stylus back where a person left it (device m), at rest, and carry on
        with the current phase: a reach is re-planned from the tool (it may have moved
        anywhere), a close or lift goes on from here."""
        self.x = [float(v) for v in x_device_m]
        self.v = [0.0, 0.0, 0.0]
        self.ff = np.array(self.x)
        self.corr[:] = 0.0
        self._xeq = tuple(self.x)
        if self.phase == "reach":
            self._plan(np.asarray(tool_world_m, float))
            self.phase_t0 = t_s

    def dynamics(self, dt_s: float, force_device_n) -> None:
        """One tick of the hand: ``m a = k (x_eq - x) - c v + F`` (semi-implicit Euler,
        stable for these stiffnesses at 1 ms), device frame, plain floats."""
        k, c, im = self._k, self._c, 1.0 / self._m
        x, v, xe = self.x, self.v, self._xeq
        for i in range(3):
            a = (k * (xe[i] - x[i]) - c * v[i] + force_device_n[i]) * im
            v[i] += a * dt_s
            x[i] += v[i] * dt_s
