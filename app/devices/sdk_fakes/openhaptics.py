"""A fake of pyOpenHaptics (``pyOpenHaptics.hd``, ``.hd_callback.hd_callback``,
``.hd_device.HapticDevice``): a stylus at ``position_mm`` read through
``hd.get_transform()`` (a column-major 4x4 ``hduMatrix`` of ctypes doubles, mm, as
OpenHaptics reports it), ``hd.get_buttons()``, ``hd.set_force([fx, fy, fz])`` in N,
and an asynchronous scheduler thread calling the wrapped callback at ``servo_rate_hz``.
``fail_init=True`` behaves as pyOpenHaptics does when no device answers: ``init_device``
prints and returns None.
"""

from __future__ import annotations

import ctypes
import functools
import threading
import time
from types import SimpleNamespace

from app.devices.sdk_fakes.eventlog import EventLog

hduMatrix = (ctypes.c_double * 4) * 4
HD_CALLBACK_DONE, HD_CALLBACK_CONTINUE = 0, 1


class FakeOpenHaptics:
    """One fake Touch. ``sdk.hd``, ``sdk.hd_callback``, ``sdk.HapticDevice`` are what
    the adapter imports from pyOpenHaptics."""

    def __init__(
        self,
        *,
        position_mm: tuple[float, float, float] = (0.0, 0.0, 0.0),
        servo_rate_hz: float = 1000.0,
        fail_init: bool = False,
        log_path: str | None = None,
        first_tick_delay_s: float = 0.0,
    ) -> None:
        """``first_tick_delay_s``: the scheduler's first callback comes that late (a
        real scheduler thread starts when the OS gets round to it)."""
        self.position_mm = list(position_mm)
        self.first_tick_delay_s = float(first_tick_delay_s)
        self.buttons = 0
        self.force_n = [0.0, 0.0, 0.0]
        self.servo_rate_hz = servo_rate_hz
        self.fail_init = fail_init
        self.log = EventLog(log_path)
        self.frames = 0
        self.initialized = False
        self.scheduler_running = False
        self._callback = None
        self._thread: threading.Thread | None = None
        self._last_logged: tuple[float, float, float] | None = None
        fake = self
        self.hd = SimpleNamespace(
            init_device=self._init_device,
            enable_force=lambda: fake.log.add("enable_force"),
            start_scheduler=self._start_scheduler,
            stop_scheduler=self._stop_scheduler,
            close_device=self._close_device,
            get_transform=self._get_transform,
            get_buttons=lambda: fake.buttons,
            set_force=self._set_force,
            get_error=lambda: False,
            get_current_device=lambda: 1 if fake.initialized else None,
            begin_frame=lambda _id: None,
            end_frame=self._end_frame,
            get_model=lambda: "Touch (fake)",
            get_vendor=lambda: "3D Systems (fake)",
        )
        self.hd_callback = SimpleNamespace(
            hd_callback=self._hd_callback,
            hdAsyncSheduler=self._schedule,
            hdSyncSheduler=self._schedule,
        )
        self.HapticDevice = self._device_class()

    # ---- pyOpenHaptics.hd ----
    def _init_device(self, name: str = "Default Device"):
        if self.fail_init:
            print("Unable to initialize the device. Check the connection!")
            return None
        self.initialized = True
        self.log.add("init", name.replace(" ", "_"))
        return 1

    def _start_scheduler(self) -> None:
        self.scheduler_running = True

    def _stop_scheduler(self) -> None:
        self.scheduler_running = False
        t, self._thread = self._thread, None
        if t is not None:
            t.join(timeout=2.0)

    def _close_device(self, _id) -> None:
        self.initialized = False
        self.log.add("close")

    def _get_transform(self):
        m = hduMatrix()
        for i in range(4):
            m[i][i] = 1.0
        m[3][0], m[3][1], m[3][2] = self.position_mm
        return m

    def _set_force(self, feedback) -> None:
        f = (float(feedback[0]), float(feedback[1]), float(feedback[2]))
        self.force_n = list(f)
        if f != self._last_logged:  # log changes only (1 kHz otherwise)
            self._last_logged = f
            self.log.add("force", *f)

    def _end_frame(self, _id) -> None:
        self.frames += 1

    # ---- pyOpenHaptics.hd_callback ----
    def _hd_callback(self, fn):
        @functools.wraps(fn)
        def wrapped(*_args):
            self.hd.begin_frame(1)
            fn()
            self.hd.end_frame(1)
            return HD_CALLBACK_CONTINUE

        return wrapped

    def _schedule(self, callback) -> None:
        self._callback = callback
        self._thread = threading.Thread(target=self._servo, name="fake-hd-servo", daemon=True)
        self._thread.start()

    def _servo(self) -> None:
        period = 1.0 / self.servo_rate_hz
        if self.first_tick_delay_s > 0.0:
            time.sleep(self.first_tick_delay_s)
        nxt = time.monotonic()
        while self.scheduler_running and self.initialized:
            if self._callback() != HD_CALLBACK_CONTINUE:
                break
            nxt += period
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                nxt = time.monotonic()

    # ---- pyOpenHaptics.hd_device ----
    def _device_class(self):
        fake = self

        class HapticDevice:
            def __init__(self, callback, device_name="Default Device", scheduler_type="async"):
                self.id = fake.hd.init_device(device_name)
                fake.hd.enable_force()
                fake.hd.start_scheduler()
                fake.hd_callback.hdAsyncSheduler(callback)

            def close(self):
                fake.hd.stop_scheduler()
                fake.hd.close_device(self.id)

        return HapticDevice
