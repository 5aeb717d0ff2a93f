"""What a simulated (or fake) device set adds beyond the four device kinds, as one typed
object instead of a dict probed with ``hasattr``.

A :class:`~app.devices.base.DeviceSet` built from real devices has ``sim = None``. One
with a simulated world (or the fakes' stand-in world) carries a :class:`SimControls`:

- ``world``: stepped in lockstep with the haptic tick; rebuilt for a new scene seed;
- ``trial_monitor``: decides success/failure of a simulated trial (None: a person does);
- ``operator_input``: who operates the simulation (the simulated eye and hand, or a
  person at a browser: mouse = gaze, steps = stylus);
- ``clock``: the clock the simulated devices stamp their samples on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

Vec3 = tuple[float, float, float]


class SteppedWorld(Protocol):
    """A simulation advanced by the runtime core, one haptic period per tick.

    ``seed`` is the scene layout's seed (the console rebuilds its own copy of the scene
    when it changes). ``reset(seed=None)`` starts a fresh trial world (None keeps the
    layout); the clock keeps running. ``qpos()`` is the joint state for the console's
    scene mirror (None when there is none)."""

    t_s: float
    seed: int

    def step(self, dt_s: float) -> None: ...
    def reset(self, *, seed: int | None = None) -> None: ...
    def qpos(self) -> np.ndarray | None: ...


class TrialMonitor(Protocol):
    """Success/failure detector of a simulated trial: ``update(t_s)`` returns None while
    undecided, else ``(success, reason)``; ``reset(t_s)`` judges a new trial afresh."""

    def update(self, t_s: float) -> tuple[bool, str | None] | None: ...
    def reset(self, t_s: float) -> None: ...


class OperatorInputLike(Protocol):
    """One browser operator message (``app.runtime.api.OperatorInput`` has this shape):
    gaze on the camera image (image px) and/or a stylus displacement (device frame, m)."""

    gaze_x_px: float | None
    gaze_y_px: float | None
    stylus_delta_device_m: Vec3 | None
    close: bool | None


class OperatorInputSink(Protocol):
    """Who operates a simulated device set: ``kind`` is ``"simulated"`` or ``"person"``;
    ``set_kind`` switches; ``apply`` takes one browser operator message."""

    kind: str

    def set_kind(self, kind: str) -> None: ...
    def apply(self, cmd: OperatorInputLike) -> None: ...


@dataclass
class SimControls:
    """The simulation's extras of a device set; see the module docstring."""

    world: SteppedWorld | None = None
    trial_monitor: TrialMonitor | None = None
    operator_input: OperatorInputSink | None = None
    clock: Callable[[], float] | None = None
