"""What the core does with a simulated device set's extras (:class:`~app.devices.
sim_controls.SimControls`): step the world in lockstep, rebuild it for a new scene or
restart it for a new trial, ask the trial monitor for a verdict, pass a person's input
on, switch who operates, report the joint state and the scene seed. With real devices
(``devices.sim`` None) there is no world: the operator is a person, no monitor judges.
:func:`device_clock` is the clock the core is driven with.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from app.devices.base import DeviceSet
from app.runtime.api import OperatorInput, SetOperator

EventFn = Callable[[float, str, str, str], None]
WarnFn = Callable[[str, str], None]


def device_clock(devices: DeviceSet) -> Callable[[], float]:
    """The clock the devices stamp their samples on: the simulation's (``sim.clock``,
    else its world's ``t_s``) for a simulated set, else the host's monotonic clock."""
    sim = devices.sim
    if sim is not None and sim.clock is not None:
        return sim.clock
    if sim is not None and sim.world is not None:
        world = sim.world
        return lambda: float(world.t_s)
    return time.monotonic


class SimLink:
    def __init__(self, devices: DeviceSet, *, event: EventFn, warn_once: WarnFn) -> None:
        sim = devices.sim
        self._simulated = bool(devices.simulated)
        self.world = sim.world if sim is not None else None
        self.monitor = sim.trial_monitor if sim is not None else None
        self._operator = sim.operator_input if sim is not None else None
        self._sinks = devices.operator_input_sinks()  # browser-fed devices
        self._event = event
        self._warn_once = warn_once

    @property
    def operator_kind(self) -> str:
        """``"simulated"`` or ``"person"``: the operator input's kind; without one, a
        simulated set is operated by its simulation (or a test), real devices by a
        person."""
        k = self._operator.kind if self._operator is not None else None
        if k in ("simulated", "person"):
            return k
        if self._sinks:
            return "person"  # a person at the operator page feeds the browser devices
        return "simulated" if self._simulated else "person"

    @property
    def scene_seed(self) -> int | None:
        """The simulated scene's layout seed (the console rebuilds its scene on a change)."""
        seed = self.world.seed if self.world is not None else None
        return int(seed) if isinstance(seed, int | np.integer) else None

    def qpos(self) -> np.ndarray | None:
        """A copy of the world's joint state, for the console's scene mirror."""
        q = self.world.qpos() if self.world is not None else None
        return None if q is None else np.array(q, dtype=float, copy=True)

    def new_scene(self, seed: int) -> bool:
        """Rebuild the world with layout ``seed`` (and its trial monitor); False without
        a world."""
        if self.world is None:
            return False
        self.world.reset(seed=seed)
        return True

    def reset_world(self) -> None:
        """A fresh trial world with the same layout."""
        if self.world is not None:
            self.world.reset(seed=None)

    def restart_monitor(self, now_s: float) -> None:
        """Same world, new trial: judged afresh (a decided monitor would end it)."""
        if self.monitor is not None:
            self.monitor.reset(now_s)

    def verdict(self, now_s: float) -> tuple[bool, str | None] | None:
        """The monitor's ``(success, reason)``, or None while undecided."""
        return self.monitor.update(now_s)

    def operator_input(self, cmd: OperatorInput) -> None:
        """The operator page's input: to the simulated person (when a world has one) and
        to every browser-fed device."""
        if self._operator is None and not self._sinks:
            self._warn_once("operator", "these devices take no browser operator input")
            return
        if self._operator is not None:
            self._operator.apply(cmd)
        if self._sinks:
            gaze = None
            if cmd.gaze_x_px is not None and cmd.gaze_y_px is not None:
                gaze = (cmd.gaze_x_px, cmd.gaze_y_px)
            for device in self._sinks:
                device.take_operator_input(gaze, cmd.stylus_delta_device_m, cmd.close)

    def set_operator(self, cmd: SetOperator, now_s: float) -> None:
        if self._operator is None:
            self._warn_once(
                "operator-kind", f"these devices cannot switch the operator to {cmd.kind!r}"
            )
            return
        before = self.operator_kind
        self._operator.set_kind(cmd.kind)
        if self.operator_kind != before:
            self._event(now_s, "operator", cmd.who, f"{before} -> {self.operator_kind}")
