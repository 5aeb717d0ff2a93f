"""The simulated eye and eye tracker (simulation).

It looks at points of the scene (world frame) that the simulated operator attends to,
projects them into the camera image and onto the operator's screen (the video pane),
and produces tracker samples at ``rate_hz`` with:

* fixations with fixational drift (a random walk) and microsaccades;
* saccades between points (duration from amplitude and peak speed; samples along the
  way, with a small landing error);
* tracker noise (Gaussian, per axis);
* blinks (both eyes invalid for ~150 ms) and tracking losses (invalid for a while);
* a behaviour script given by the operator: ``scan`` (looking around the objects),
  ``look_ahead`` (fixating the target, the ~3 s before the reach), ``reach`` (mostly the
  target, with glances at the hand and the obstacles), ``approach`` (the final approach
  and the close: eyes on the target, no new glances).

All angles in degrees of visual angle, converted with the screen's local scale at its
centre (``px_per_deg``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.devices.base import GazeSample
from app.sim.config import EyeConfig, ScreenConfig

Phase = str  # "scan" | "look_ahead" | "reach" | "idle"


@dataclass(frozen=True)
class Attention:
    """Points the eye may look at now, world frame (metres)."""

    target_world_m: tuple[float, float, float]
    tool_world_m: tuple[float, float, float]
    obstacles_world_m: tuple[tuple[float, float, float], ...]
    extras_world_m: tuple[tuple[float, float, float], ...] = ()


# a glance lasts glance_duration_s times a uniform factor in this range
GLANCE_DURATION_SPREAD = (0.7, 1.3)


def longest_glance_s(config: EyeConfig) -> float:
    """The longest glance (at the hand or an obstacle) the simulated eye makes (s)."""
    return config.glance_duration_s * GLANCE_DURATION_SPREAD[1]


@dataclass(frozen=True)
class PanePlacement:
    """Where the camera image is drawn on the operator's screen (screen px); the gaze
    pipeline maps screen px back to image px with the same placement (the system builds
    both from ``gaze.video_pane``)."""

    x_px: float
    y_px: float
    width_px: float
    height_px: float

    @classmethod
    def full_screen(cls, screen: ScreenConfig) -> PanePlacement:
        return cls(0.0, 0.0, float(screen.width_px), float(screen.height_px))


def px_per_deg(screen: ScreenConfig) -> float:
    """Screen px per degree of visual angle at the screen centre."""
    cm_per_px = 0.5 * (screen.width_cm / screen.width_px + screen.height_cm / screen.height_px)
    return 1.0 / math.degrees(math.atan(cm_per_px / screen.distance_cm))


class SimEye:
    """Generates :class:`GazeSample` on the operator's screen (px), seeded.

    ``image_px_of(p_world)`` projects a world point into the camera image (u, v) px;
    ``pane`` maps that onto the screen.
    """

    def __init__(
        self,
        config: EyeConfig,
        screen: ScreenConfig,
        image_size_px: tuple[int, int],
        image_px_of: Callable[[tuple[float, float, float]], tuple[float, float]],
        *,
        pane: PanePlacement,
        rng: np.random.Generator,
        t0_s: float = 0.0,
    ) -> None:
        self.cfg = config
        self.screen = screen
        self.pane = pane
        self.image_w, self.image_h = image_size_px
        self.image_px_of = image_px_of
        self.rng = rng
        self.ppd = px_per_deg(screen)
        self.period_s = 1.0 / config.rate_hz
        self.next_sample_t_s = t0_s
        self.phase: Phase = "idle"
        # aim: which point, its kind, until when
        self.aim_kind = "center"
        self.aim_index = 0
        self.aim_until_s = t0_s
        self.eye_px = np.array([screen.width_px / 2.0, screen.height_px / 2.0])
        self.offset_px = np.zeros(2)  # landing error + drift + microsaccades, screen px
        self.saccade: tuple[np.ndarray, np.ndarray, float, float] | None = None
        self.next_micro_s = t0_s + self._exp(1.0 / max(config.microsaccade_rate_hz, 1e-6))
        self.next_blink_s = t0_s + self._exp(config.blink_interval_s)
        self.blink_end_s = -1.0
        rate_loss = config.loss_rate_per_min / 60.0
        self.next_loss_s = t0_s + self._exp(1.0 / rate_loss) if rate_loss > 0 else math.inf
        self.loss_end_s = -1.0
        self.next_glance_s = math.inf
        self.samples: list[GazeSample] = []
        self.last_aim_screen_px: tuple[float, float] | None = None

    def _exp(self, mean_s: float) -> float:
        return float(self.rng.exponential(mean_s))

    # ---- mapping -------------------------------------------------------------------
    def image_to_screen(self, u_px: float, v_px: float) -> tuple[float, float]:
        p = self.pane
        return (
            p.x_px + u_px / self.image_w * p.width_px,
            p.y_px + v_px / self.image_h * p.height_px,
        )

    def screen_to_image(self, x_px: float, y_px: float) -> tuple[float, float]:
        p = self.pane
        return (
            (x_px - p.x_px) / p.width_px * self.image_w,
            (y_px - p.y_px) / p.height_px * self.image_h,
        )

    def _aim_point_world(self, att: Attention) -> tuple[float, float, float]:
        if self.aim_kind == "target":
            return att.target_world_m
        if self.aim_kind == "tool":
            return att.tool_world_m
        if self.aim_kind == "obstacle" and att.obstacles_world_m:
            return att.obstacles_world_m[self.aim_index % len(att.obstacles_world_m)]
        if self.aim_kind == "extra" and att.extras_world_m:
            return att.extras_world_m[self.aim_index % len(att.extras_world_m)]
        return att.target_world_m

    # ---- behaviour -----------------------------------------------------------------
    def set_phase(self, phase: Phase, t_s: float) -> None:
        """Change the behaviour (the operator calls this on its own phase changes)."""
        if phase == self.phase:
            return
        self.phase = phase
        if phase == "approach":
            return  # keep looking where it looks; back to the target after a glance
        if phase in ("look_ahead", "reach"):
            self._new_aim("target", 0, t_s, math.inf)
            self.next_glance_s = t_s + (
                self._exp(self.cfg.glance_interval_s) if phase == "reach" else math.inf
            )
        elif phase == "scan":
            self.aim_until_s = t_s  # choose a new point now

    def aim_at(self, kind: str, index: int, t_s: float, until_s: float = math.inf) -> None:
        """Look at ``kind`` number ``index`` (``"target"``, ``"tool"``, ...) from ``t_s``
        until ``until_s`` (a saccade there at the next sample)."""
        self._new_aim(kind, index, t_s, until_s)

    def _new_aim(self, kind: str, index: int, t_s: float, until_s: float) -> None:
        changed = (kind, index) != (self.aim_kind, self.aim_index)
        self.aim_kind, self.aim_index, self.aim_until_s = kind, index, until_s
        if changed:
            self.saccade = None  # computed at the next sample from the current eye
            self._pending_saccade = True

    def _schedule(self, t_s: float, att: Attention) -> None:
        cfg = self.cfg
        if self.phase == "scan" and t_s >= self.aim_until_s:
            n_obs, n_ext = len(att.obstacles_world_m), len(att.extras_world_m)
            choices = ["target", "tool"] + ["obstacle"] * n_obs + ["extra"] * n_ext
            k = int(self.rng.integers(len(choices)))
            kind = choices[k]
            index = k - 2 if kind == "obstacle" else (k - 2 - n_obs if kind == "extra" else 0)
            lo, hi = cfg.fixation_duration_s
            self._new_aim(kind, index, t_s, t_s + float(self.rng.uniform(lo, hi)))
        elif self.phase == "approach":
            if self.aim_kind != "target" and t_s >= self.aim_until_s:
                self._new_aim("target", 0, t_s, math.inf)
        elif self.phase == "reach":
            if self.aim_kind != "target" and t_s >= self.aim_until_s:
                self._new_aim("target", 0, t_s, math.inf)
                self.next_glance_s = t_s + self._exp(cfg.glance_interval_s)
            elif self.aim_kind == "target" and t_s >= self.next_glance_s:
                n_obs = len(att.obstacles_world_m)
                if n_obs and self.rng.random() < 0.35:
                    kind, index = "obstacle", int(self.rng.integers(n_obs))
                else:
                    kind, index = "tool", 0
                lo, hi = GLANCE_DURATION_SPREAD
                dur = cfg.glance_duration_s * float(self.rng.uniform(lo, hi))
                self._new_aim(kind, index, t_s, t_s + dur)
                self.next_glance_s = math.inf

    # ---- sampling ------------------------------------------------------------------
    def advance(self, t_s: float, att: Attention) -> None:
        """Produce every sample due up to ``t_s`` (appended to ``samples``)."""
        while self.next_sample_t_s <= t_s + 1e-12:
            self._sample(self.next_sample_t_s, att)
            self.next_sample_t_s += self.period_s

    def drain(self) -> list[GazeSample]:
        out, self.samples = self.samples, []
        return out

    def _sample(self, t: float, att: Attention) -> None:
        cfg, rng = self.cfg, self.rng
        self._schedule(t, att)
        u, v = self.image_px_of(self._aim_point_world(att))
        if math.isfinite(u) and math.isfinite(v):
            aim = np.array(self.image_to_screen(u, v))
        else:
            aim = np.array([self.screen.width_px / 2.0, self.screen.height_px / 2.0])
        self.last_aim_screen_px = (float(aim[0]), float(aim[1]))
        if getattr(self, "_pending_saccade", False):
            self._pending_saccade = False
            start = self.eye_px.copy()
            amp_deg = float(np.linalg.norm(aim - start)) / self.ppd
            if amp_deg > 0.5:
                dur = amp_deg / cfg.saccade_speed_deg_per_s * 1.6 + 0.02
                self.saccade = (start, aim, t, dur)
            # landing error ~ 5 % of the amplitude, then a fresh drift
            self.offset_px = rng.normal(0.0, 0.05 * max(amp_deg, 0.2) * self.ppd, 2)
        if self.saccade is not None:
            start, end, t0, dur = self.saccade
            f = (t - t0) / dur
            if f >= 1.0:
                self.saccade = None
                eye = aim + self.offset_px
            else:
                s = 0.5 - 0.5 * math.cos(math.pi * max(f, 0.0))  # smooth velocity profile
                eye = start + s * (end + self.offset_px - start)
        else:
            # fixation: drift (random walk) and microsaccades around the aim point
            self.offset_px += (
                rng.normal(0.0, cfg.drift_deg_per_sqrt_s * math.sqrt(self.period_s), 2) * self.ppd
            )
            if t >= self.next_micro_s:
                ang = rng.uniform(0, 2 * math.pi)
                amp = cfg.microsaccade_amplitude_deg * float(rng.uniform(0.5, 1.5)) * self.ppd
                self.offset_px += amp * np.array([math.cos(ang), math.sin(ang)])
                self.next_micro_s = t + self._exp(1.0 / max(cfg.microsaccade_rate_hz, 1e-6))
            # the fixational offset stays within ~1 deg (drift is corrected)
            n = float(np.linalg.norm(self.offset_px))
            if n > self.ppd:
                self.offset_px *= self.ppd / n
            eye = aim + self.offset_px
        self.eye_px = eye
        # blinks and tracking loss
        if t >= self.next_blink_s:
            self.blink_end_s = t + cfg.blink_duration_s * float(rng.uniform(0.7, 1.4))
            self.next_blink_s = self.blink_end_s + self._exp(cfg.blink_interval_s)
        if t >= self.next_loss_s:
            lo, hi = cfg.loss_duration_s
            self.loss_end_s = t + float(rng.uniform(lo, hi))
            rate = cfg.loss_rate_per_min / 60.0
            self.next_loss_s = self.loss_end_s + self._exp(1.0 / rate)
        noise = rng.normal(0.0, cfg.noise_deg * self.ppd, 2)
        if t < self.blink_end_s:
            self.samples.append(GazeSample(t, math.nan, math.nan, False, False))
        elif t < self.loss_end_s:
            # one eye lost first, as trackers often report, then both
            left = bool(rng.random() < 0.3)
            self.samples.append(GazeSample(t, math.nan, math.nan, left, False))
        else:
            x = float(eye[0] + noise[0])
            y = float(eye[1] + noise[1])
            self.samples.append(GazeSample(t, x, y, True, True))
