"""Adjustment of the aids by the intent confidence, SPEC section 7.

- ``sci = (ci - t) / (1 - t)`` if ``ci >= t`` else ``(ci - t) / t`` (``t`` the threshold,
  0.6 by default), so ``sci`` runs from -1 (ci = 0) to 1 (ci = 1);
- each boundary parameter moves from the task's initial value by ``sci * max_adjust``
  and is clamped to its range (S -2 cm, H +5 cm, theta +25 deg; S 1-7 cm, H 0-15 cm,
  theta 5-85 deg);
- guidance gain ``clamp(sci, 0, 1)``;
- the rendered boundary follows the adjusted one at a bounded rate
  (:class:`BoundaryRateLimiter`), and a new target starts with H at 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from app.controller.boundary import BoundaryParams


@dataclass(frozen=True, slots=True, kw_only=True)
class BoundaryAdjust:
    """Per-parameter adjustment at ``sci = 1`` (signed; SI units)."""

    bottom_radius_m: float = -0.02
    height_m: float = 0.05
    wall_angle_deg: float = 25.0

    def __post_init__(self) -> None:
        for name in ("bottom_radius_m", "height_m", "wall_angle_deg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"BoundaryAdjust.{name} must be finite")


@dataclass(frozen=True, slots=True, kw_only=True)
class BoundaryRanges:
    """Allowed (min, max) of each parameter (SI units); the paper's ranges by default."""

    bottom_radius_m: tuple[float, float] = (0.01, 0.07)
    height_m: tuple[float, float] = (0.0, 0.15)
    wall_angle_deg: tuple[float, float] = (5.0, 85.0)

    def __post_init__(self) -> None:
        for name in ("bottom_radius_m", "height_m", "wall_angle_deg"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"BoundaryRanges.{name} = {(lo, hi)!r}: need finite min <= max")
        if self.bottom_radius_m[0] < 0.0 or self.height_m[0] < 0.0:
            raise ValueError("BoundaryRanges: radius and height must be >= 0")
        if not (self.wall_angle_deg[0] > 0.0 and self.wall_angle_deg[1] <= 90.0):
            raise ValueError("BoundaryRanges.wall_angle_deg must lie within (0, 90]")


@dataclass(frozen=True, slots=True, kw_only=True)
class BoundaryRates:
    """Largest rate of change of the rendered boundary (SPEC 7 defaults)."""

    bottom_radius_m_per_s: float = 0.05
    height_m_per_s: float = 0.05
    wall_angle_deg_per_s: float = 50.0

    def __post_init__(self) -> None:
        for name in ("bottom_radius_m_per_s", "height_m_per_s", "wall_angle_deg_per_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"BoundaryRates.{name} = {v!r}: must be > 0")


PAPER_MAX_ADJUST = BoundaryAdjust()
PAPER_RANGES = BoundaryRanges()
PAPER_RATES = BoundaryRates()


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def scaled_confidence(ci: float, threshold: float = 0.6) -> float:
    """Scaled confidence ``sci`` in [-1, 1] from ``ci`` in [0, 1] (clamped)."""
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold = {threshold!r}: must be in (0, 1)")
    if not math.isfinite(ci):
        raise ValueError(f"ci = {ci!r}: must be finite")
    ci = _clamp(float(ci), 0.0, 1.0)
    if ci >= threshold:
        return (ci - threshold) / (1.0 - threshold)
    return (ci - threshold) / threshold


def adjust_boundary(
    initial: BoundaryParams,
    sci: float,
    *,
    max_adjust: BoundaryAdjust = PAPER_MAX_ADJUST,
    ranges: BoundaryRanges = PAPER_RANGES,
) -> BoundaryParams:
    """The task's initial boundary moved by ``sci * max_adjust``, clamped to ``ranges``."""
    if not math.isfinite(sci):
        raise ValueError(f"sci = {sci!r}: must be finite")
    return BoundaryParams(
        bottom_radius_m=_clamp(
            initial.bottom_radius_m + sci * max_adjust.bottom_radius_m, *ranges.bottom_radius_m
        ),
        height_m=_clamp(initial.height_m + sci * max_adjust.height_m, *ranges.height_m),
        wall_angle_deg=_clamp(
            initial.wall_angle_deg + sci * max_adjust.wall_angle_deg, *ranges.wall_angle_deg
        ),
    )


def guidance_gain(sci: float) -> float:
    """Guidance gain ``clamp(sci, 0, 1)``: none below the threshold, full at ci = 1."""
    if not math.isfinite(sci):
        raise ValueError(f"sci = {sci!r}: must be finite")
    return _clamp(float(sci), 0.0, 1.0)


def _toward(cur: float, goal: float, max_step: float) -> float:
    d = goal - cur
    if d > max_step:
        return cur + max_step
    if d < -max_step:
        return cur - max_step
    return goal


class BoundaryRateLimiter:
    """The rendered boundary: follows the set (adjusted) boundary at bounded rates.

    State is three plain floats. :meth:`new_target` drops H to 0 (boundary off) so that
    it rises again at the height rate; S and theta keep their rendered values.
    """

    __slots__ = ("rates", "bottom_radius_m", "height_m", "wall_angle_deg", "_primed")

    def __init__(self, *, rates: BoundaryRates = PAPER_RATES) -> None:
        self.rates = rates
        self.bottom_radius_m = 0.0
        self.height_m = 0.0
        self.wall_angle_deg = 45.0
        self._primed = False

    def reset(self, params: BoundaryParams | None = None) -> None:
        """Forget the state. With ``params`` the rendered boundary jumps to it; without,
        the next :meth:`step` starts from its set S and theta with H = 0."""
        if params is None:
            self._primed = False
            self.height_m = 0.0
            return
        self.bottom_radius_m = params.bottom_radius_m
        self.height_m = params.height_m
        self.wall_angle_deg = params.wall_angle_deg
        self._primed = True

    def new_target(self) -> None:
        """A new target: H restarts at 0 and rises at its rate."""
        self.height_m = 0.0

    def step_raw(self, s_set: float, h_set: float, th_set: float, dt_s: float) -> None:
        """Advance by ``dt_s`` toward the set values (plain floats, hot path)."""
        if not self._primed:
            self.bottom_radius_m = s_set
            self.wall_angle_deg = th_set
            self.height_m = 0.0
            self._primed = True
        r = self.rates
        self.bottom_radius_m = _toward(self.bottom_radius_m, s_set, r.bottom_radius_m_per_s * dt_s)
        self.height_m = _toward(self.height_m, h_set, r.height_m_per_s * dt_s)
        self.wall_angle_deg = _toward(self.wall_angle_deg, th_set, r.wall_angle_deg_per_s * dt_s)

    def step(self, set_params: BoundaryParams, dt_s: float) -> BoundaryParams:
        """Advance by ``dt_s`` (s) toward ``set_params``; returns the rendered boundary."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s = {dt_s!r}: must be finite and >= 0")
        self.step_raw(
            set_params.bottom_radius_m, set_params.height_m, set_params.wall_angle_deg, dt_s
        )
        return self.rendered

    @property
    def rendered(self) -> BoundaryParams:
        return BoundaryParams(
            bottom_radius_m=self.bottom_radius_m,
            height_m=self.height_m,
            wall_angle_deg=self.wall_angle_deg,
        )
