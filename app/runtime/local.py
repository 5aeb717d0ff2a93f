"""``InProcessRuntime``: a :class:`~app.runtime.api.RuntimeHandle` that drives a
:class:`~app.runtime.core.Core` from a thread of the caller's process.

For tests and development only: another busy Python thread in the same process (the
console) stalls a 1 kHz loop (p99 6.1 ms measured here), so real use goes through
:func:`app.runtime.process.start_runtime`. Same handle, same commands.

``camera_frame()`` renders on the caller's thread from the devices' camera while the
tick thread is paused between ticks (the simulation's state is not thread-safe), so in
this mode a render delays the loop; that is acceptable for tests and dev, and is exactly
what the process runtime avoids.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from app.runtime.api import (
    Command,
    CoreUnavailable,
    EStop,
    ParamSchema,
    SetParams,
    Snapshot,
    TunableParams,
)
from app.runtime.core import Core
from app.runtime.core_health import CoreHealth, exit_reason, with_core_info
from app.runtime.sim_link import device_clock
from app.runtime.station_line import StationLine, StationLineReader

log = logging.getLogger("app.runtime.local")


class InProcessRuntime:
    """Drive ``core`` at its haptic rate from a daemon thread on ``clock``.

    ``clock`` must be the clock the devices stamp their samples on (default
    ``devices.sim.clock`` for a simulated set, else ``time.monotonic``).
    ``realtime=False`` ticks as fast as possible instead of pacing by the wall clock
    (still on ``clock``), for headless tests.
    """

    def __init__(
        self,
        core: Core,
        *,
        clock: Callable[[], float] | None = None,
        realtime: bool = True,
        start: bool = True,
    ) -> None:
        self._core = core
        self._clock = clock or device_clock(core.devices)
        self._realtime = realtime
        self._period_s = 1.0 / core.config.haptic_rate_hz
        self._publish_period_s = 1.0 / core.config.publish_rate_hz
        self._lock = threading.Lock()  # held by the tick thread during each tick
        self._stop = threading.Event()
        self._snapshot: Snapshot | None = None
        self._thread: threading.Thread | None = None
        self._closed = False
        self._health = CoreHealth()
        self._decorated: tuple[Snapshot, bool, int, Snapshot] | None = None
        self._station = StationLine()
        self.ticks = 0
        self.error: BaseException | None = None
        with self._lock:
            self._snapshot = core.snapshot()
        if start:
            self.start()

    def start(self) -> None:
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="gazeguide-core", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_t = time.monotonic()
        next_pub = next_t
        gaze_seen = -1
        on_gaze = self._core.config.publish_on_gaze
        station = StationLineReader(self._station)
        try:
            while not self._stop.is_set():
                if self._realtime:
                    delay = next_t - time.monotonic()
                    if delay > 0.0003:
                        time.sleep(delay - 0.0003)
                    while time.monotonic() < next_t:
                        pass
                    next_t += self._period_s
                    if time.monotonic() - next_t > 0.1:  # far behind: resync, no burst
                        next_t = time.monotonic()
                with self._lock:
                    station_estop = station.engage(self._core)
                    self._core.tick(self._clock())
                    station.ack_if_holding(self._core)
                    self.ticks += 1
                    now = time.monotonic()
                    g = self._core.gaze_samples_processed
                    if now >= next_pub or (on_gaze and g != gaze_seen) or station_estop:
                        gaze_seen = g
                        self._snapshot = self._core.snapshot()
                        next_pub = now + self._publish_period_s
                if not self._realtime:
                    time.sleep(0)  # let readers take the lock
        except BaseException as exc:  # noqa: BLE001 - the core itself failed: report it
            self.error = exc
            log.exception("core thread died")
            self._core.safe_stop()
            self._health.died(None, exit_reason(None, f"{type(exc).__name__}: {exc}"))

    @property
    def core(self) -> Core:
        """The core this handle drives (tests and dev look at what it runs with)."""
        return self._core

    # ---- RuntimeHandle ---------------------------------------------------------------

    @property
    def running(self) -> bool:
        """Whether the core's thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def snapshot(self) -> Snapshot:
        """The latest snapshot with ``extra["core"]`` (a dead core thread's says so)."""
        snap = self._snapshot
        assert snap is not None
        h = self._health
        d = self._decorated
        if d is None or d[0] is not snap or d[1] != h.alive or d[2] != h.restarts:
            d = (snap, h.alive, h.restarts, with_core_info(snap, h))
            self._decorated = d  # the same object again while nothing changed
        return d[3]

    def params(self) -> TunableParams:
        return self._core.params()

    def param_schema(self) -> ParamSchema:
        return self._core.param_schema

    def submit(self, command: Command) -> None:
        """Queue ``command``; a parameter update out of range raises
        :class:`~app.runtime.api.ParamsOutOfRange` and nothing is queued."""
        if self._closed:
            raise RuntimeError("runtime is closed")
        if not self._health.alive:
            raise CoreUnavailable(f"core process died: {self._health.reason}")
        if isinstance(command, SetParams):
            self._core.param_schema.apply(self._core.params(), command.update)
        self._core.submit(command)

    def station_line(self) -> StationLine:
        """The e-stop station's line to this core (read at every tick edge)."""
        return self._station

    def camera_frame(self) -> tuple[float, np.ndarray] | None:
        cam = self._core.devices.camera
        with self._lock:
            t = self._clock()
            try:
                img = cam.read_color()
            except Exception as exc:  # noqa: BLE001 - display only
                log.warning("camera frame failed: %r", exc)
                return None
        return (t, img)

    def wait_ticks(self, n: int, *, timeout_s: float = 10.0) -> None:
        """Block until ``n`` more ticks ran (tests)."""
        target = self.ticks + n
        end = time.monotonic() + timeout_s
        while self.ticks < target:
            if self.error is not None:
                raise RuntimeError("core thread died") from self.error
            if time.monotonic() > end:
                raise TimeoutError(f"{n} ticks did not run within {timeout_s} s")
            time.sleep(0.001)
        with self._lock:
            self._snapshot = self._core.snapshot()

    def restart(self) -> None:
        """A fresh tick thread for the same core, e-stopped (a supervisor re-arms)."""
        if self._closed:
            raise RuntimeError("runtime is closed")
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            if self._thread.is_alive():
                raise RuntimeError("core thread did not stop for the restart")
        self._core.submit(EStop(who="core restart"))
        with self._lock:
            self._core.tick(self._clock())  # the e-stop lands before any force
            self._snapshot = self._core.snapshot()
        self.error = None
        self._stop = threading.Event()
        self._thread = None
        self._health.restarted()
        self.start()

    def close(self) -> None:
        """Stop the loop (bounded: at most ~1 s), zero the force, hold the robot.
        Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._core.safe_stop()

    def __enter__(self) -> InProcessRuntime:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
