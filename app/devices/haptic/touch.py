"""3D Systems (Geomagic) Touch through pyOpenHaptics (``pip install gazeguide[touch]``,
plus OpenHaptics' ``libHD.so`` and the Touch device driver from 3D Systems).

pyOpenHaptics loads libHD when imported, so it is imported in :meth:`TouchHaptic.connect`
only. The servo callback (OpenHaptics' scheduler thread, 1 kHz) owns the device tick:
it reads the pose, hands the sample to ``servo_tick`` and outputs the force that
returns. The default ``servo_tick`` stores the sample for ``read*`` and returns the
last :meth:`write_force` while that is younger than ``force_timeout_s`` (zero
otherwise); the watchdog's device process installs its own (commands from shared
memory). Every force is clamped to the device's peak force.
"""

from __future__ import annotations

import importlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app.devices.base import DeviceDisconnected, DeviceUnavailable, StylusSample
from app.devices.haptic.config import TouchHapticConfig
from app.devices.reads import LatestSlot

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)

LINUX_HINTS = (
    "check: (1) OpenHaptics for Linux and the Touch driver are installed and libHD.so "
    "is on LD_LIBRARY_PATH (ldconfig -p | grep libHD); (2) the device shows in "
    "Touch_Setup and Touch_Diagnostic, with the name given in device_name; (3) your "
    "user may open it (USB Touch: /dev/ttyACM*, add yourself to the dialout group; "
    "Ethernet Touch: same subnet, the config file in ~/.3dsystems); (4) no other "
    "program (another gazeguide, Touch_Diagnostic) holds the device"
)

SDK_MODULE = "pyOpenHaptics"  # the SDK `gazeguide devices list` checks


@dataclass(frozen=True)
class OpenHapticsSdk:
    """What the adapter uses of pyOpenHaptics."""

    hd: Any  # pyOpenHaptics.hd
    hd_callback: Callable  # pyOpenHaptics.hd_callback.hd_callback
    HapticDevice: type  # pyOpenHaptics.hd_device.HapticDevice


def import_openhaptics() -> OpenHapticsSdk:
    try:
        hd = importlib.import_module("pyOpenHaptics.hd")
        cb = importlib.import_module("pyOpenHaptics.hd_callback")
        dev = importlib.import_module("pyOpenHaptics.hd_device")
    except ImportError as exc:
        raise DeviceUnavailable(
            f"Touch needs pyOpenHaptics: pip install 'gazeguide[touch]' ({exc})"
        ) from exc
    except OSError as exc:  # CDLL("libHD.so") failed
        raise DeviceUnavailable(
            "Touch: pyOpenHaptics is installed but OpenHaptics' libHD.so cannot be "
            f"loaded ({exc}); install OpenHaptics for Linux and the Touch driver "
            "(3D Systems support site) and put libHD.so on LD_LIBRARY_PATH"
        ) from exc
    return OpenHapticsSdk(hd=hd, hd_callback=cb.hd_callback, HapticDevice=dev.HapticDevice)


def clamp_force(f: Vec3, max_n: float) -> Vec3:
    """``f`` scaled onto the ball of radius ``max_n``; non-finite -> zero."""
    if not all(math.isfinite(v) for v in f):
        return ZERO3
    n = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    if n <= max_n:
        return f
    k = max_n / n
    return (f[0] * k, f[1] * k, f[2] * k)


class TouchHaptic:
    """:class:`~app.devices.base.HapticDevice` for the Touch; device frame as
    OpenHaptics (x right, y up, z toward the operator), metres."""

    force_feedback = True

    def __init__(
        self,
        config: TouchHapticConfig,
        *,
        force_limit_n: float,
        sdk: OpenHapticsSdk | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.force_limit_n = float(
            min(force_limit_n, config.max_force_n) if config.max_force_n else force_limit_n
        )
        self._sdk = sdk
        self._clock = clock
        self._device: Any = None
        self._slot: LatestSlot[StylusSample] = LatestSlot("Touch stylus", clock)
        self._cmd: tuple[float, Vec3] = (-math.inf, ZERO3)
        self.servo_tick: Callable[[StylusSample], Vec3] = self._default_tick
        self._prev: tuple[float, Vec3] | None = None
        self._vel: Vec3 = ZERO3
        self.servo_ticks = 0
        self._last_fresh_t = None
        self._error: BaseException | None = None
        self._lock = threading.Lock()

    # ---- lifecycle ----
    def connect(self) -> None:
        if self._device is not None:
            return
        sdk = self._sdk or import_openhaptics()
        self._sdk = sdk
        callback = sdk.hd_callback(self._servo)
        self._callback = callback  # keep the C callback alive
        device = sdk.HapticDevice(
            callback=callback, device_name=self.config.device_name, scheduler_type="async"
        )
        if getattr(device, "id", None) is None:  # pyOpenHaptics only prints on failure
            try:
                device.close()
            finally:
                raise DeviceDisconnected(
                    f"Touch {self.config.device_name!r} failed to initialize; {LINUX_HINTS}"
                )
        self._device = device
        self._error = None

    def close(self) -> None:
        device, self._device = self._device, None
        if device is None:
            return
        self._cmd = (-math.inf, ZERO3)
        try:
            self._sdk.hd.set_force([0.0, 0.0, 0.0])
        finally:
            device.close()

    @property
    def is_connected(self) -> bool:
        return self._device is not None and self._error is None

    # ---- servo thread ----
    def _servo(self) -> None:
        hd = self._sdk.hd
        try:
            t = self._clock()
            m = hd.get_transform()
            p = (m[3][0] * 1e-3, m[3][1] * 1e-3, m[3][2] * 1e-3)
            buttons = int(hd.get_buttons())
            self._update_velocity(t, p)
            sample = StylusSample(
                t_s=t,
                pos_device_m=p,
                vel_device_m_s=self._vel,
                button_close=bool(buttons & (1 << (self.config.close_button - 1))),
            )
            self._slot.put(sample, t)
            f = clamp_force(self.servo_tick(sample), self.force_limit_n)
        except Exception as exc:  # never leave a force on when the tick breaks
            self._error = exc
            f = ZERO3
        hd.set_force([f[0], f[1], f[2]])
        self.servo_ticks += 1

    def _update_velocity(self, t: float, p: Vec3) -> None:
        prev, self._prev = self._prev, (t, p)
        if prev is None or t <= prev[0]:
            return
        dt = t - prev[0]
        a = 1.0 - math.exp(-2.0 * math.pi * self.config.velocity_filter_hz * dt)
        raw = tuple((p[i] - prev[1][i]) / dt for i in range(3))
        self._vel = tuple(self._vel[i] + a * (raw[i] - self._vel[i]) for i in range(3))

    def _default_tick(self, sample: StylusSample) -> Vec3:
        t_cmd, f = self._cmd
        if sample.t_s - t_cmd > self.config.force_timeout_s:
            return ZERO3
        return f

    # ---- HapticDevice ----
    def _check(self) -> None:
        if self._device is None:
            raise DeviceDisconnected("Touch not connected")
        if self._error is not None:
            raise DeviceDisconnected(f"Touch servo callback failed: {self._error!r}")

    def read(self) -> StylusSample:
        self._check()
        return self._slot.latest(math.inf)

    def read_fresh(self, timeout_s: float) -> StylusSample:
        self._check()
        return self._slot.wait_fresh(timeout_s)

    def read_latest(self, max_age_s: float) -> StylusSample:
        self._check()
        return self._slot.latest(max_age_s)

    def write_force(self, force_device_n: Vec3) -> None:
        self._check()
        f = tuple(float(v) for v in force_device_n)
        if len(f) != 3 or not all(math.isfinite(v) for v in f):
            self._cmd = (-math.inf, ZERO3)
            raise ValueError(f"force must be 3 finite numbers, got {force_device_n!r}")
        self._cmd = (self._clock(), f)  # one tuple: the servo thread reads it whole


def build(config: TouchHapticConfig, context: Any = None) -> TouchHaptic:
    """The Touch, clamped to the controller config's device peak force."""
    return TouchHaptic(
        config,
        force_limit_n=peak_force_n(context),
        clock=getattr(context, "clock", time.monotonic),
    )


def peak_force_n(context: Any) -> float:
    """``controller.device.peak_force_n`` of the context's controller config (the
    embedded default when the context has none)."""
    controller = getattr(context, "controller", None)
    if controller is None:
        from app.config.controller import ControllerConfig

        controller = ControllerConfig()
    return float(controller.device.peak_force_n)
