"""A 3Dconnexion SpaceMouse as the operator's input (``pip install
gazeguide[spacemouse]``: pyspacemouse, which needs the system's hidapi,
``apt install libhidapi-hidraw0``, and read access to /dev/hidraw*: a udev rule).

Position only: there is NO force feedback (``force_feedback = False``;
``write_force`` accepts and drops the force), so guidance and the boundary are seen in
the console, not felt. A thread polls the puck at ``rate_hz`` and integrates its
deflection (a velocity, ``speed_m_s`` at full scale, past a ``deadband``) into a stylus
position held inside ``half_extent_m``. pyspacemouse's axes (x right, y away from the
user, z up) map to the device frame (x right, y up, z toward the operator).
"""

from __future__ import annotations

import importlib
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from app.devices.base import DeviceDisconnected, DeviceUnavailable, StylusSample
from app.devices.haptic.config import SpaceMouseHapticConfig
from app.devices.reads import LatestSlot

SDK_MODULE = "pyspacemouse"  # the SDK `gazeguide devices list` checks


def import_pyspacemouse() -> Any:
    try:
        return importlib.import_module("pyspacemouse")
    except (ImportError, OSError) as exc:
        raise DeviceUnavailable(
            "SpaceMouse needs pyspacemouse and the hidapi library: pip install "
            f"'gazeguide[spacemouse]' and apt install libhidapi-hidraw0 ({exc})"
        ) from exc


def _deadband(v: float, band: float) -> float:
    if abs(v) <= band:
        return 0.0
    return math.copysign((abs(v) - band) / (1.0 - band), v)


class SpaceMouseHaptic:
    """:class:`~app.devices.base.HapticDevice` over a SpaceMouse (no force output)."""

    force_feedback = False

    def __init__(
        self,
        config: SpaceMouseHapticConfig,
        *,
        sdk: Any = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._clock = clock
        self._sdk = sdk
        self._dev: Any = None
        self._slot: LatestSlot[StylusSample] = LatestSlot("SpaceMouse", clock)
        self._pos = [0.0, 0.0, 0.0]
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self.forces_dropped = 0

    def connect(self) -> None:
        if self._dev is not None:
            return
        sm = self._sdk or import_pyspacemouse()
        self._sdk = sm
        try:
            dev = sm.open(device=self.config.device_name, nonblocking=True)
        except Exception as exc:
            dev, why = None, f" ({exc})"
        else:
            why = ""
        if not dev:
            raise DeviceDisconnected(
                f"no SpaceMouse could be opened{why}: is it plugged in (lsusb shows "
                "3Dconnexion), and may this user read /dev/hidraw* (a udev rule with "
                'MODE="0666" for vendor 256f/046d)? Stop spacenavd if it holds the device'
            )
        self._dev = dev
        self._error = None
        self._stop.clear()
        self._thread = threading.Thread(target=self._poll, name="spacemouse", daemon=True)
        self._thread.start()

    def close(self) -> None:
        dev, self._dev = self._dev, None
        if dev is None:
            return
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None:
            t.join(timeout=2.0)
        dev.close()

    @property
    def is_connected(self) -> bool:
        return self._dev is not None and self._error is None

    def _poll(self) -> None:
        cfg = self.config
        period = 1.0 / cfg.rate_hz
        t_prev = self._clock()
        try:
            while not self._stop.wait(period):
                st = self._dev.read()
                t = self._clock()
                dt, t_prev = t - t_prev, t
                v = (
                    cfg.speed_m_s * _deadband(float(st.x), cfg.deadband),
                    cfg.speed_m_s * _deadband(float(st.z), cfg.deadband),
                    -cfg.speed_m_s * _deadband(float(st.y), cfg.deadband),
                )
                he = cfg.half_extent_m
                for i in range(3):
                    self._pos[i] = min(max(self._pos[i] + v[i] * dt, -he[i]), he[i])
                buttons = list(st.buttons)
                pressed = len(buttons) > cfg.close_button and bool(buttons[cfg.close_button])
                s = StylusSample(
                    t_s=t,
                    pos_device_m=(self._pos[0], self._pos[1], self._pos[2]),
                    vel_device_m_s=v,
                    button_close=pressed,
                )
                self._slot.put(s, t)
        except Exception as exc:
            self._error = exc

    def _check(self) -> None:
        if self._dev is None:
            raise DeviceDisconnected("SpaceMouse not connected")
        if self._error is not None:
            raise DeviceDisconnected(f"SpaceMouse failed: {self._error!r}")

    def read(self) -> StylusSample:
        self._check()
        return self._slot.wait_fresh(1.0) if self._slot.count == 0 else self._slot.latest(math.inf)

    def read_fresh(self, timeout_s: float) -> StylusSample:
        self._check()
        return self._slot.wait_fresh(timeout_s)

    def read_latest(self, max_age_s: float) -> StylusSample:
        self._check()
        return self._slot.latest(max_age_s)

    def write_force(self, force_device_n) -> None:
        self._check()
        self.forces_dropped += 1  # no actuator: nothing to output


def build(config: SpaceMouseHapticConfig, context: Any = None) -> SpaceMouseHaptic:
    return SpaceMouseHaptic(config, clock=getattr(context, "clock", time.monotonic))


def discover(timeout_s: float = 1.0) -> list[str]:
    sm = import_pyspacemouse()
    return [f"SpaceMouse {name}" for name in sm.get_connected_devices()]
