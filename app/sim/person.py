"""A person at a browser as the operator of the simulation (simulation).

``PersonOperator`` is the simulated device set's ``sim.operator_input``: the
runtime core calls ``set_kind(kind)`` on :class:`~app.runtime.api.SetOperator` and
``apply(cmd)`` on :class:`~app.runtime.api.OperatorInput`.

With kind ``"person"``:

* gaze: the simulated eye tracker (:class:`~app.sim.devices.SimGaze`) emits samples at
  its rate from the latest mouse position, mapped image px -> operator-screen px
  through the video pane the gaze pipeline maps back with (``SimConfig.screen``); the
  samples are lost (invalid, NaN) while no mouse position has arrived for more than
  ``PersonConfig.gaze_timeout_s`` or while the mouse is outside the image;
* stylus: the simulated stylus (:class:`~app.sim.devices.SimHaptic`) is where the summed
  displacements put it (device frame, m), clamped to the usable box; its velocity is a
  low-pass of the motion; the force the controller writes is still computed and reported
  (a person at a browser cannot feel it, the console shows it);
* ``close`` is the stylus button (fingers / scissors); each press is an attempt;
* the simulated eye and hand pause.

Back to ``"simulated"``: the simulated hand resumes from where the stylus is now (it
re-plans its reach from the tool), the simulated eye resumes sampling from now.
Input that only makes sense for a person (stylus steps, close) is ignored while the
simulated operator operates and counted in ``ignored_inputs``; mouse positions are kept.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

from app.devices.base import GazeSample
from app.sim.config import PersonConfig, SimConfig

KINDS = ("simulated", "person")


class OperatedWorld(Protocol):
    """What a :class:`PersonOperator` uses of the world it runs in (a
    :class:`~app.sim.world.SimWorld`): its clock, config, the camera image's place on the
    screen, the camera, the simulated hand, and two hooks."""

    t_s: float
    cfg: SimConfig
    pane: Any  # x_px, y_px, width_px, height_px on the operator's screen
    camera: Any  # .intrinsics (width_px, height_px)
    operator: Any  # the simulated hand (.button)

    def stylus_device_m(self) -> tuple[float, float, float]: ...

    def resume_simulated_operator(self, x_device_m: tuple[float, float, float]) -> None: ...


class PersonOperator:
    """The browser operator's state inside a :class:`~app.sim.world.SimWorld`."""

    def __init__(self, world: OperatedWorld, config: PersonConfig | None = None) -> None:
        from app.gaze.geometry import VideoPane

        self.world = world
        self.cfg = config or PersonConfig()
        self.kind = "simulated"
        s = world.pane  # the camera image's place on the screen (gaze.video_pane)
        k = world.camera.intrinsics
        self.image_size_px = (int(k.width_px), int(k.height_px))
        self.pane = VideoPane(
            x_px=s.x_px,
            y_px=s.y_px,
            width_px=s.width_px,
            height_px=s.height_px,
            image_width_px=int(k.width_px),
            image_height_px=int(k.height_px),
        )
        self.period_s = 1.0 / float(world.cfg.eye.rate_hz)
        self.stylus_device_m = [0.0, 0.0, 0.0]
        self.vel_device_m_s = [0.0, 0.0, 0.0]
        self._prev_device_m = [0.0, 0.0, 0.0]
        self.button = False
        self.attempts = 0  # presses of close while a person operates
        self.ignored_inputs = 0
        self.mouse_image_px: tuple[float, float] | None = None
        self.mouse_t_s = -math.inf
        self.next_sample_t_s = world.t_s
        self.samples: list[GazeSample] = []

    @property
    def active(self) -> bool:
        return self.kind == "person"

    # ---- commands ---------------------------------------------------------------------
    def set_kind(self, kind: str) -> None:
        """``"person"`` or ``"simulated"`` (see module docstring)."""
        if kind not in KINDS:
            raise ValueError(f"operator kind {kind!r}: expected one of {', '.join(KINDS)}")
        if kind == self.kind:
            return
        w = self.world
        if kind == "person":
            # take over the stylus where the simulated hand holds it, button as it is
            self._home(w.stylus_device_m())
            self.button = bool(w.operator.button)
            self.next_sample_t_s = w.t_s
            self.kind = "person"
        else:
            self.kind = "simulated"
            w.resume_simulated_operator(tuple(self.stylus_device_m))

    def apply(self, cmd) -> None:
        """One :class:`~app.runtime.api.OperatorInput` (image px, device m)."""
        w = self.world
        if cmd.gaze_x_px is not None and cmd.gaze_y_px is not None:
            u, v = float(cmd.gaze_x_px), float(cmd.gaze_y_px)
            if not (math.isfinite(u) and math.isfinite(v)):
                raise ValueError(f"gaze must be finite image px, got ({u!r}, {v!r})")
            self.mouse_image_px = (u, v)
            self.mouse_t_s = w.t_s
        person_only = cmd.stylus_delta_device_m is not None or cmd.close is not None
        if not self.active:
            if person_only:
                self.ignored_inputs += 1
            return
        if cmd.stylus_delta_device_m is not None:
            d = tuple(float(x) for x in cmd.stylus_delta_device_m)
            if len(d) != 3 or not all(math.isfinite(x) for x in d):
                raise ValueError(f"stylus delta must be 3 finite numbers (m), got {d!r}")
            he = self.cfg.stylus_half_extent_m
            for i in range(3):
                self.stylus_device_m[i] = min(max(self.stylus_device_m[i] + d[i], -he[i]), he[i])
        if cmd.close is not None:
            closed = bool(cmd.close)
            if closed and not self.button:
                self.attempts += 1
            self.button = closed

    # ---- world hooks ------------------------------------------------------------------
    def _home(self, x_device_m) -> None:
        he = self.cfg.stylus_half_extent_m
        x = [min(max(float(x_device_m[i]), -he[i]), he[i]) for i in range(3)]
        self.stylus_device_m = x
        self._prev_device_m = list(x)
        self.vel_device_m_s = [0.0, 0.0, 0.0]

    def rehome(self, x_device_m) -> None:
        """A fresh trial world: the virtual stylus starts where the simulated hand would
        (over the tool's home), the button open."""
        self._home(x_device_m)
        self.button = False

    def step(self, t_s: float, dt_s: float) -> None:
        """One haptic tick while a person operates: stylus velocity, gaze samples."""
        a = dt_s / (self.cfg.stylus_velocity_tau_s + dt_s)
        x, xp, v = self.stylus_device_m, self._prev_device_m, self.vel_device_m_s
        for i in range(3):
            v[i] += a * ((x[i] - xp[i]) / dt_s - v[i])
            xp[i] = x[i]
        while self.next_sample_t_s <= t_s + 1e-12:
            self.samples.append(self._sample(self.next_sample_t_s))
            self.next_sample_t_s += self.period_s

    def _sample(self, t: float) -> GazeSample:
        m = self.mouse_image_px
        if m is not None and t - self.mouse_t_s <= self.cfg.gaze_timeout_s:
            xy = self.pane.image_to_screen(m[0], m[1])
            if xy is not None:
                return GazeSample(t, float(xy[0]), float(xy[1]), True, True)
        return GazeSample(t, math.nan, math.nan, False, False)

    def drain(self) -> list[GazeSample]:
        out, self.samples = self.samples, []
        return out


__all__ = ["PersonOperator", "OperatedWorld", "KINDS"]
