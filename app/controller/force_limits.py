"""The haptic device's own force limits and its stylus friction (Geomagic Touch by default).

A Touch gives 3.3 N peak force and about 0.9 N continuously (its motors heat); the paper
put "a small amount of constant friction" on the stylus to steady the hand. Per tick
(1 kHz, plain floats), on the total force the assist computed, in the device frame:

1. friction: ``-friction_n * v / max(|v|, friction_velocity_m_s)``, a constant force
   against the stylus's motion, tapered linearly below ``friction_velocity_m_s`` so a
   stylus at rest feels none and the force never chatters around zero speed;
2. peak cap: the magnitude is at most ``peak_force_n``;
3. continuous limit: the moving average of the rendered magnitude over the window
   ``continuous_window_s`` never exceeds ``continuous_force_n``. The average is
   exponential with that window as its time constant (as a motor's heating follows its
   load; a boxcar with a hard bound would replay its own history, bursts and gaps, once
   per window). Short pulls up to the peak pass; a force held above the continuous
   rating is lowered smoothly, since the cap falls from the peak toward the continuous
   rating as the average rises through the last ``taper_fraction`` of it, and a hard
   bound keeps the average itself at or under the rating on every tick.

:meth:`ForceLimiter.note_zero` is the safe state: zero rendered and the average
restarted from zero (the status then shows 0 for every force, the average included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True, kw_only=True)
class ForceLimitSettings:
    """Device force limits (N), the averaging window (s), the stylus friction (N) and the
    speed (m/s, device frame) below which friction tapers to zero, the tick rate (Hz)."""

    peak_force_n: float = 3.3
    continuous_force_n: float = 0.9
    continuous_window_s: float = 1.0
    taper_fraction: float = 0.25
    friction_n: float = 0.1
    friction_velocity_m_s: float = 0.01
    rate_hz: float = 1000.0

    def __post_init__(self) -> None:
        for name in ("peak_force_n", "continuous_force_n", "continuous_window_s", "rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"ForceLimitSettings.{name} = {v!r}: must be > 0")
        if self.continuous_force_n > self.peak_force_n:
            raise ValueError(
                f"ForceLimitSettings.continuous_force_n = {self.continuous_force_n!r} exceeds "
                f"peak_force_n = {self.peak_force_n!r}"
            )
        if not (0.0 < self.taper_fraction <= 1.0):
            raise ValueError(
                f"ForceLimitSettings.taper_fraction = {self.taper_fraction!r}: must be in (0, 1]"
            )
        if not (math.isfinite(self.friction_n) and 0.0 <= self.friction_n <= self.peak_force_n):
            raise ValueError(
                f"ForceLimitSettings.friction_n = {self.friction_n!r}: must be in "
                f"[0, peak_force_n = {self.peak_force_n}]"
            )
        if not (math.isfinite(self.friction_velocity_m_s) and self.friction_velocity_m_s > 0.0):
            raise ValueError(
                f"ForceLimitSettings.friction_velocity_m_s = {self.friction_velocity_m_s!r}: "
                "must be > 0"
            )

    @property
    def average_gain(self) -> float:
        """Weight of one tick in the exponential average: ``1 - exp(-dt / window)``."""
        return -math.expm1(-1.0 / (self.rate_hz * self.continuous_window_s))


class ForceLimiter:
    """Friction, peak cap and continuous limit of one device (module docstring).

    One loop owns it; per tick :meth:`limit` with that tick's force and stylus velocity
    (device frame), then :meth:`render` with the force finally rendered."""

    __slots__ = ("settings", "_a", "_avg", "_last_n", "_cap")

    def __init__(self, settings: ForceLimitSettings | None = None) -> None:
        self.settings = settings if settings is not None else ForceLimitSettings()
        self._a = self.settings.average_gain
        self.reset()

    def reset(self) -> None:
        """Average back to zero (a fresh device, or the safe state)."""
        self._avg = 0.0
        self._last_n = 0.0
        self._cap = self.settings.peak_force_n

    def update_settings(self, settings: ForceLimitSettings) -> None:
        """New limits from the next tick; the average carries over."""
        self.settings = settings
        self._a = settings.average_gain

    @property
    def average_force_n(self) -> float:
        """Moving average of the rendered magnitude over the window (N)."""
        return self._avg

    @property
    def last_force_n(self) -> float:
        """Magnitude rendered at the last tick (N)."""
        return self._last_n

    def friction(self, vx: float, vy: float, vz: float) -> tuple[float, float, float]:
        """The stylus friction at velocity ``v`` (device m/s), device N."""
        st = self.settings
        mu = st.friction_n
        if mu == 0.0:
            return 0.0, 0.0, 0.0
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        k = -mu / (speed if speed > st.friction_velocity_m_s else st.friction_velocity_m_s)
        return k * vx, k * vy, k * vz

    def allowed_force_n(self) -> float:
        """The largest magnitude this tick may render (N)."""
        st = self.settings
        cont = st.continuous_force_n
        avg = self._avg
        band = st.taper_fraction * cont
        lo = cont - band
        if avg <= lo:
            cap = st.peak_force_n
        elif avg >= cont:
            cap = cont
        else:
            cap = st.peak_force_n - (st.peak_force_n - cont) * (avg - lo) / band
        # hard bound: with this tick's value averaged in, the average stays <= cont
        room = avg + (cont - avg) / self._a
        if room < cap:
            cap = room if room > 0.0 else 0.0
        return cap

    def limit(
        self, fx: float, fy: float, fz: float, vx: float, vy: float, vz: float
    ) -> tuple[float, float, float]:
        """This tick's force (device N) with the friction at stylus velocity ``v`` (device
        m/s) added and its magnitude capped (peak, continuous). Call :meth:`render` with
        what is finally rendered (after any other limit) to close the tick."""
        ffx, ffy, ffz = self.friction(vx, vy, vz)
        self._cap = self.allowed_force_n()
        return self._capped(fx + ffx, fy + ffy, fz + ffz)

    def render(self, fx: float, fy: float, fz: float) -> tuple[float, float, float]:
        """The force to render (device N): capped to this tick's cap again (a later rate
        limit may have moved it) and put into the average."""
        fx, fy, fz = self._capped(fx, fy, fz)
        mag = math.sqrt(fx * fx + fy * fy + fz * fz)
        avg = self._avg + self._a * (mag - self._avg)
        self._avg = avg if avg > 1e-12 else 0.0
        self._last_n = mag
        return fx, fy, fz

    def _capped(self, fx: float, fy: float, fz: float) -> tuple[float, float, float]:
        cap = self._cap
        n2 = fx * fx + fy * fy + fz * fz
        if n2 > cap * cap:
            k = cap / math.sqrt(n2)
            return fx * k, fy * k, fz * k
        return fx, fy, fz

    def note_zero(self) -> None:
        """The safe state rendered zero: the average restarts from zero."""
        self.reset()
