"""The fakes as one device set (no physics), for tests and runtime development.
A fake set is labelled simulated (``simulated=True``): nothing in it is a real device.

The fakes are scriptable: tests set ``haptic.pos_device_m``, ``haptic.stale_by_s``,
``haptic.fail``, queue gaze samples with ``gaze.feed(...)``, and read what the core wrote
(``haptic.forces``, ``robot.commands``, ``robot.holds``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from app.devices.base import DeviceSet
from app.devices.depth.fake import FakeCamera
from app.devices.gaze.fake import FakeGaze
from app.devices.haptic.fake import FakeHaptic
from app.devices.robot.fake import FakeRobot
from app.devices.sim_controls import OperatorInputLike, SimControls

Vec3 = tuple[float, float, float]


class FakeClock:
    """A settable clock shared by the fake devices (seconds)."""

    def __init__(self, t_s: float = 0.0) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


class FakeWorld:
    """Counts lockstep steps; ``qpos()`` is a small vector that moves with time."""

    def __init__(self) -> None:
        self.t_s = 0.0
        self.seed = 0
        self.steps = 0
        self.resets: list[int | None] = []
        self.fail: BaseException | None = None

    def step(self, dt_s: float) -> None:
        if self.fail is not None:
            raise self.fail
        self.t_s += dt_s
        self.steps += 1

    def reset(self, *, seed: int | None = None) -> None:
        self.resets.append(seed)
        if seed is not None:
            self.seed = int(seed)
        self.t_s = 0.0

    def qpos(self) -> np.ndarray:
        return np.array([self.t_s, math.sin(self.t_s), 0.0, 0.0, 0.0, 0.0])


class FakeOperatorInput:
    """The fake set's operator input: with kind ``"person"`` the mouse (image px; the
    fake camera's image is the fake screen) is the tracker's steady gaze until
    ``gaze_timeout_s`` after the last position, stylus steps move
    ``haptic.pos_device_m`` (clamped to +-``half_extent_m``), ``close`` is the button.
    With ``"simulated"`` the test's script drives the fakes; person-only input is
    ignored (counted in ``ignored_inputs``)."""

    def __init__(
        self,
        haptic: FakeHaptic,
        gaze: FakeGaze,
        *,
        gaze_timeout_s: float = 0.5,
        half_extent_m: Vec3 = (0.08, 0.06, 0.035),
    ) -> None:
        self.haptic, self.gaze = haptic, gaze
        self.kind = "simulated"
        self.gaze_timeout_s = gaze_timeout_s
        self.half_extent_m = half_extent_m
        self.ignored_inputs = 0
        self._scripted_fixate: tuple[float, float] | None = None

    def set_kind(self, kind: str) -> None:
        if kind not in ("simulated", "person"):
            raise ValueError(f"operator kind {kind!r}: expected 'simulated' or 'person'")
        if kind == self.kind:
            return
        g = self.gaze
        if kind == "person":
            self._scripted_fixate = g.fixate_px
            g.fixate_px, g.fixate_until_s = None, None
        else:
            g.fixate_px, g.fixate_until_s = self._scripted_fixate, None
        self.kind = kind

    def apply(self, cmd: OperatorInputLike) -> None:
        person = self.kind == "person"
        if cmd.gaze_x_px is not None and cmd.gaze_y_px is not None and person:
            self.gaze.fixate_px = (float(cmd.gaze_x_px), float(cmd.gaze_y_px))
            self.gaze.fixate_until_s = self.gaze.clock() + self.gaze_timeout_s
        if cmd.stylus_delta_device_m is None and cmd.close is None:
            return
        if not person:
            self.ignored_inputs += 1
            return
        if cmd.stylus_delta_device_m is not None:
            p, d, he = self.haptic.pos_device_m, cmd.stylus_delta_device_m, self.half_extent_m
            self.haptic.pos_device_m = tuple(
                min(max(float(p[i]) + float(d[i]), -he[i]), he[i]) for i in range(3)
            )
        if cmd.close is not None:
            self.haptic.button_close = bool(cmd.close)


def fake_controls(
    haptic: FakeHaptic, gaze: FakeGaze, clock: Callable[[], float], *, world: bool = True
) -> SimControls:
    """The fakes' extras: a :class:`FakeWorld` (unless ``world=False``), a
    :class:`FakeOperatorInput` over ``haptic`` and ``gaze``, and ``clock``."""
    return SimControls(
        world=FakeWorld() if world else None,
        operator_input=FakeOperatorInput(haptic, gaze),
        clock=clock,
    )


def make_fake_devices(clock: Callable[[], float], *, world: bool = True) -> DeviceSet:
    """A connected fake DeviceSet on ``clock`` (labelled simulated and fake)."""
    haptic, gaze = FakeHaptic(clock), FakeGaze(clock)
    ds = DeviceSet(
        haptic=haptic,
        gaze=gaze,
        camera=FakeCamera(),
        robot=FakeRobot(clock),
        simulated=True,
        sim=fake_controls(haptic, gaze, clock, world=world),
    )
    for d in ds.all():
        d.connect()
    return ds
