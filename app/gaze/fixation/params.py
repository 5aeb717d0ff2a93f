"""Parameters, labels and outputs of the fixation filter (rule: :mod:`app.gaze.fixation`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

from app.gaze.geometry import ScreenGeometry

Label = Literal["fixation", "saccade", "lost"]

#: Integer label codes of the batch functions, and their names.
FIXATION, SACCADE, LOST = 0, 1, 2
LABEL_NAMES: tuple[Label, Label, Label] = ("fixation", "saccade", "lost")

#: Most recent valid samples kept for the speed reference (rule 2): at rates above
#: ``SPEED_HISTORY / speed_span_s`` (8 kHz with the default span) the span shortens.
SPEED_HISTORY = 64

_RAD_TO_DEG = 180.0 / math.pi


@dataclass(frozen=True, slots=True, kw_only=True)
class FixationConfig:
    """Parameters of the fixation filter (see :mod:`app.gaze.fixation` for the rule).

    Speeds are in deg/s (``*_deg_s``) and distances in deg (``*_deg``) when a screen
    geometry is given, in screen px/s and px (``*_px_s``, ``*_px``) otherwise; the ``*_k``
    factors multiply the running noise estimates; times in s; ``noise_window`` and
    ``noise_update_every`` count valid samples. Defaults: one set for every tracker and
    rate, chosen by recording-wise cross-validation on hand-labelled EyeLink data and
    checked on the simulated recordings (``bench/gaze_detectors.py``; README).
    """

    speed_span_s: float = 0.008
    onset_span_s: float = 0.005
    long_span_s: float = 0.028
    saccade_speed_k: float = 3.5
    saccade_speed_floor_deg_s: float = 20.0
    saccade_speed_floor_px_s: float = 750.0
    settle_speed_k: float = 6.0
    settle_threshold_ratio: float = 0.8
    settle_calm_s: float = 0.001
    settle_time_s: float = 0.02
    onset_k: float = -0.5
    onset_k_at_floor: float = 0.5
    onset_k_caught_late: float = 0.0
    onset_move_k: float = 2.0
    noise_init_speed_deg_s: float = 10.0
    noise_init_speed_px_s: float = 380.0
    noise_init_scatter_deg: float = 0.1
    noise_init_scatter_px: float = 4.0
    noise_window: int = 512
    noise_update_every: int = 32
    scatter_baseline: int = 8
    max_gap_s: float = 0.1
    decision_delay_samples: int = 1
    event_confirm_within_s: float = 0.004

    def __post_init__(self) -> None:
        positive = ("speed_span_s", "saccade_speed_k", "saccade_speed_floor_deg_s",
                    "saccade_speed_floor_px_s", "settle_speed_k", "noise_init_speed_deg_s",
                    "noise_init_speed_px_s", "noise_init_scatter_deg",
                    "noise_init_scatter_px", "max_gap_s", "settle_threshold_ratio")  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"FixationConfig.{name} must be a finite number > 0, got {value!r}"
                )
        for name in ("settle_calm_s", "settle_time_s", "event_confirm_within_s", "onset_span_s",
                     "onset_move_k", "long_span_s"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"FixationConfig.{name} must be >= 0, got {value!r}")
        for name in ("onset_k", "onset_k_at_floor", "onset_k_caught_late"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"FixationConfig.{name} must be finite, got {value!r}")
        if self.decision_delay_samples not in (0, 1) or isinstance(
            self.decision_delay_samples, bool
        ):
            raise ValueError(
                "FixationConfig.decision_delay_samples must be 0 or 1, "
                f"got {self.decision_delay_samples!r}"
            )
        for name in ("noise_window", "noise_update_every", "scatter_baseline"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"FixationConfig.{name} must be an int >= 1, got {value!r}")


class FixationEstimate(NamedTuple):
    """The filter's output for one sample: the window centroid (screen px; NaN when lost),
    whether the gaze is fixating, how long the current window has lasted (s), and the
    sample's online label. ``prev_label``/``prev_t_s``: the final label (rule 6) of the
    previous valid sample and its time, decided by this sample; None/NaN when this sample
    is lost or there was no previous valid sample. Immutable; a named tuple rather than a
    frozen dataclass because ``push()`` makes one per sample, and a frozen dataclass's
    ``__init__`` (one ``object.__setattr__`` per field) took 1.8 us of its ~8.5 us."""

    x_px: float
    y_px: float
    fixating: bool
    duration_s: float
    label: Label
    prev_label: Label | None = None
    prev_t_s: float = math.nan


class UnitScales:
    """Squared thresholds in the chosen unit (deg with a geometry, px without) and the
    local squared scale (unit^2 per px^2) of a displacement at a screen point."""

    __slots__ = ("geometry", "k2", "d2", "cx", "cy", "cmx", "cmy", "saccade_k2",
                 "saccade_floor2", "settle_k2", "settle_ratio2", "onset_k", "onset_k2",
                 "onset_floor_k", "onset_floor_k2", "onset_late_k", "onset_late_k2",
                 "onset_move_k2", "speed_init2", "onset_span", "long_span",
                 "scatter_init2")  # fmt: skip

    def __init__(self, config: FixationConfig, geometry: ScreenGeometry | None) -> None:
        self.geometry = geometry
        if geometry is None:
            floor = config.saccade_speed_floor_px_s
            speed_init = config.noise_init_speed_px_s
            scatter_init = config.noise_init_scatter_px
            self.k2 = self.d2 = self.cx = self.cy = self.cmx = self.cmy = 0.0
        else:
            floor = config.saccade_speed_floor_deg_s
            speed_init = config.noise_init_speed_deg_s
            scatter_init = config.noise_init_scatter_deg
            cm_per_px = 0.5 * (geometry.cm_per_px_x + geometry.cm_per_px_y)
            # scale^2 = k2 / (d^2 + x_cm^2 + y_cm^2) (deg^2 per px^2), see deg_per_px_at
            self.k2 = (_RAD_TO_DEG * cm_per_px) * (_RAD_TO_DEG * cm_per_px)
            self.d2 = geometry.distance_cm * geometry.distance_cm
            self.cx = geometry.width_px / 2.0
            self.cy = geometry.height_px / 2.0
            self.cmx = geometry.cm_per_px_x
            self.cmy = geometry.cm_per_px_y
        self.saccade_k2 = config.saccade_speed_k * config.saccade_speed_k
        self.saccade_floor2 = floor * floor
        self.settle_k2 = config.settle_speed_k * config.settle_speed_k
        self.settle_ratio2 = config.settle_threshold_ratio * config.settle_threshold_ratio
        self.onset_k = config.onset_k
        self.onset_k2 = config.onset_k * config.onset_k
        self.onset_floor_k = config.onset_k_at_floor
        self.onset_floor_k2 = config.onset_k_at_floor * config.onset_k_at_floor
        self.onset_late_k = config.onset_k_caught_late
        self.onset_late_k2 = config.onset_k_caught_late * config.onset_k_caught_late
        self.onset_move_k2 = config.onset_move_k * config.onset_move_k
        self.speed_init2 = speed_init * speed_init
        # rule 2: a second, shorter span only where it is shorter than the main one
        self.onset_span = 0.0 < config.onset_span_s < config.speed_span_s
        # rule 6: a longer span only where it is longer than the main one (and with the delay)
        self.long_span = config.long_span_s > config.speed_span_s and bool(
            config.decision_delay_samples
        )
        self.scatter_init2 = scatter_init * scatter_init

    def scale2(self, x: float, y: float) -> float:
        """Squared local scale at screen point (x, y) px (1 without a geometry)."""
        if self.geometry is None:
            return 1.0
        xc = (x - self.cx) * self.cmx
        yc = (y - self.cy) * self.cmy
        return self.k2 / (self.d2 + xc * xc + yc * yc)
