"""The core's safe state: the e-stop latch, fault latches (until Rearm) and the stylus
watchdog. In the safe state the force is zero and the robot holds; entering it writes
the zero force and holds the robot at once, not at the next robot period.

Also owns the force last rendered on the haptic device, and tells the controller what
was really rendered (``note_rendered``), so its force-change limit starts from there.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from app.devices.base import DeviceSet
from app.runtime.ports import ZERO3, Vec3

log = logging.getLogger("app.runtime.core")

EventFn = Callable[[float, str, str, str], None]
WarnFn = Callable[[str, str], None]
MAX_FAULT_CHARS = 500  # one fault's text in the snapshot and the log


class SafeState:
    def __init__(
        self,
        devices: DeviceSet,
        *,
        stylus_max_age_s: float,
        note_rendered: Callable[[tuple], None] | None,
        event: EventFn,
        warn_once: WarnFn,
    ) -> None:
        self._devices = devices
        self._stylus_max_age_s = stylus_max_age_s
        self.stylus_max_age_s = stylus_max_age_s  # older stylus data -> the safe state
        self._note_rendered = note_rendered
        self._event = event
        self._warn_once = warn_once
        self._estop = False
        self._sender_pending = False  # latched by the e-stop line, its sender not logged
        self._latched: dict[str, str] = {}  # source -> message, cleared by Rearm
        self.stylus_stale = False  # set by the haptic task on every sample
        self._was_holding = False
        self._force: Vec3 = ZERO3

    @property
    def holding(self) -> bool:
        """True in the safe state: zero force, robot holds."""
        return self._estop or bool(self._latched) or self.stylus_stale

    @property
    def estop(self) -> bool:
        return self._estop

    @property
    def force_device_n(self) -> Vec3:
        """The force last written to the haptic device (device frame, N)."""
        return self._force

    @property
    def any_latched(self) -> bool:
        """Whether a device or task fault is latched (checked on every tick)."""
        return bool(self._latched)

    @property
    def latched_faults(self) -> tuple[str, ...]:
        """The device and task faults latched until Rearm (not the e-stop)."""
        return tuple(self._latched.values())

    def faults(self) -> tuple[str, ...]:
        out = []
        if self._estop:
            out.append("e-stop latched (re-arm to continue)")
        out.extend(self._latched.values())
        if self.stylus_stale:
            out.append(
                f"stylus data older than {self._stylus_max_age_s * 1e3:.0f} ms: zero force, "
                "robot holds"
            )
        return tuple(out)

    def engage_estop(self, now_s: float, who: str, *, event: bool = True) -> None:
        """Latch the e-stop and write zero force now. ``event=False``: the e-stop's own
        command follows with who sent it, and that logs it and records the event (the
        core's e-stop line)."""
        if not event:
            if not self._estop:
                log.info("e-stop latched by %s; its command (who sent it) follows", who)
                self._sender_pending = True
        elif not self._estop or self._sender_pending:
            log.warning("e-stop by %s", who)  # the first latch, or the line's sender
            self._sender_pending = False
        self._estop = True
        self.write_zero_force()
        if event:
            self._event(now_s, "estop", who, "")

    def rearm(self) -> None:
        """Clear the e-stop and every latched fault."""
        self._estop = False
        self._sender_pending = False
        self._latched.clear()

    def fault(self, source: str, exc: BaseException, now_s: float) -> None:
        self.latch(source, f"{source}: {type(exc).__name__}: {exc}", now_s)

    def latch(self, source: str, msg: str, now_s: float) -> None:
        """Latch the fault ``msg`` of ``source`` until Rearm: zero force, robot holds."""
        if len(msg) > MAX_FAULT_CHARS:  # an exception may quote a whole request
            msg = msg[: MAX_FAULT_CHARS - 3] + "..."
        if source not in self._latched:
            # Once per source while latched: a message that changes every tick (a time,
            # a value) must not log and record at 1 kHz. The shown text stays current.
            log.error("fault in %s -> safe state (zero force, robot holds): %s", source, msg)
            self._event(now_s, "fault", source, msg)
        self._latched[source] = msg
        self.write_zero_force()

    def notify_rendered(self, force_device_n: tuple) -> None:
        fn = self._note_rendered
        if fn is not None:
            try:
                fn(force_device_n)
            except Exception as exc:  # noqa: BLE001 - a hint to the controller, never a fault
                self._warn_once("note_rendered", f"assist note_rendered failed: {exc!r}")

    def write_force(self, force_device_n: Vec3) -> None:
        """Render a (finite) controller force; only outside the safe state."""
        self._force = force_device_n
        self._devices.haptic.write_force(force_device_n)

    def write_zero_force(self) -> None:
        self._force = ZERO3
        self.notify_rendered(ZERO3)
        try:
            self._devices.haptic.write_force(ZERO3)
        except Exception as exc:  # noqa: BLE001
            if "haptic-write" not in self._latched:
                log.error("cannot write zero force: %r", exc)
            self._latched["haptic-write"] = f"haptic: cannot write force: {exc!r}"

    def update(self, now_s: float) -> None:
        """Once per tick: enter or leave the safe state."""
        holding = self.holding
        if holding and not self._was_holding:
            # Enter the safe state now, not at the next robot period.
            self.write_zero_force()
            try:
                self._devices.robot.hold()
            except Exception as exc:  # noqa: BLE001
                self._latched["robot-hold"] = f"robot: hold failed: {exc!r}"
                log.error("robot hold failed: %r", exc)
            self._event(now_s, "safe_state", "core", "; ".join(self.faults()))
        elif self._was_holding and not holding:
            self._event(now_s, "resume", "core", "safe state cleared")
        self._was_holding = holding
