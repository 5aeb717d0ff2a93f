"""Online adaptive-length sliding-window fixation filter (SPEC section 2).

The rule, for each *valid* sample ``i`` (both eyes tracked, finite x/y) at time ``t_i``:

1. **Noise estimates**, robust and online, so one parameter set fits every tracker:

   - *step noise* ``s``: a *step* is the distance from the previous valid sample,
     recorded only when the two are at most ``max_gap_s`` apart;
   - *scatter* ``q``: the distance of sample ``i`` from the mean of the previous
     ``scatter_baseline`` valid samples, recorded for every valid sample that has that
     many predecessors. Unlike the step it also sees correlated (filtered) tracker noise.

   Each squared estimate is the lower median of its last ``noise_window`` recorded
   squared values, recomputed after each of the first ``noise_update_every`` records
   and then after every ``noise_update_every``-th one (so a saccade's few large values
   do not move it, and it follows a change of noise level within about ``noise_window``
   samples). Before any record it is ``noise_init``. The value used for sample ``i`` is
   the one computed before ``i``'s own record.
2. **Thresholds** (the same units as the distances):
   ``step_threshold = max(step_k * s, step_floor)`` and
   ``dispersion_threshold = max(dispersion_k * q, dispersion_floor)``.
3. **Window**. The window is the run of valid samples since its start. Sample ``i``
   *breaks* it (a saccade, or the start of a new fixation) when

   - more than ``max_gap_s`` passed since the previous valid sample (a blink or data
     loss longer than that ends the fixation; shorter dropouts are bridged), or
   - its step exceeds ``step_threshold`` (a fast movement), or
   - its distance to the centroid of the window so far exceeds ``dispersion_threshold``.

   On a break the window falls back to its minimum: the single sample ``i``. Otherwise the
   window grows by ``i``: it keeps growing for as long as the gaze stays put.
4. **Output** for sample ``i``: the estimate is the window's centroid (screen px);
   ``duration_s = t_i - t_start``. The window is *settled* once one of its samples after
   the first joined it with a step of at most ``settle_k * s`` (the eye has come to
   rest: a saccade's slow tail at a high rate is not yet a fixation), or once
   ``duration_s >= settle_time_s`` (at low rates one sample period already exceeds it).
   ``fixating`` when the window is settled, holds at least ``min_samples`` samples and
   ``duration_s >= min_duration_s``; the label is ``fixation`` if fixating, ``saccade``
   if not, ``lost`` for an invalid sample (estimate NaN; an invalid sample leaves the
   window untouched). This is the *online* label, final the moment the sample arrives.
5. **Decision delay** (``decision_delay_samples`` = 1, the default; 0 turns it off). An
   online label is blind to the one sample of a saccade that is still small when it
   arrives: the eye has only begun to move, so the sample joins the fixation, and only
   the next one breaks the window. So the *final* label of valid sample ``j`` waits for
   the next valid sample ``k``: if ``j`` was labelled fixation, ``j`` had joined its
   window (was not its first sample), ``k`` breaks the window by a *step* (rule 3, within
   ``max_gap_s``), and ``j``'s offset from the centroid of the window before it, projected
   on the saccade's direction ``p_k - p_j``, exceeds ``onset_k * q`` (``q`` as used for
   ``k``; ``onset_k`` = -0.5 by default: every such sample is a saccade onset unless it lies
   clearly *behind* the centroid), ``j``'s final label is ``saccade``; otherwise it is its
   online label. Lost samples' labels are final at once. Latency added: one valid sample
   period (17 ms at 60 Hz, 2 ms at 500 Hz), up to ``max_gap_s`` while samples are lost
   (after that the label cannot change). ``push()`` still returns the undelayed estimate
   for the new sample (the runtime's fixation point does not wait) and carries the final
   label of the previous valid sample in ``prev_label`` / ``prev_t_s``.

Units: with a :class:`~app.gaze.geometry.ScreenGeometry`, every distance is converted to
degrees of visual angle with the local scale at sample ``i``
(:meth:`ScreenGeometry.deg_per_px_at`), and ``*_floor_deg``/``noise_init_deg`` apply; with
no geometry distances stay in screen px and ``*_floor_px``/``noise_init_px`` apply.
Times in seconds; any rate (30-1200 Hz), irregular or fractional timestamps and dropped
samples are fine, because the thresholds scale with the measured noise and nothing
assumes a fixed sample period. Timestamps must be finite and non-decreasing.

The batch twin (:func:`label_recording`, :func:`filter_recording`) vectorizes the same
rule and gives bit-identical results: everything is computed with +, -, *, / and
comparisons of squared distances (no ``sqrt``/``atan``, whose last bit differs between
libm and numpy), the window centroid is a difference of global running sums accumulated in
the same order, and the median is an order statistic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from app.devices.base import GazeSample
from app.gaze.geometry import ScreenGeometry

Label = Literal["fixation", "saccade", "lost"]

#: Integer label codes of the batch functions, and their names.
FIXATION, SACCADE, LOST = 0, 1, 2
LABEL_NAMES: tuple[Label, Label, Label] = ("fixation", "saccade", "lost")

_RAD_TO_DEG = 180.0 / math.pi


@dataclass(frozen=True, slots=True, kw_only=True)
class FixationConfig:
    """Parameters of the adaptive-window filter (see the module docstring for the rule).

    Distances are in degrees of visual angle (``*_deg``) when a screen geometry is given,
    in screen px (``*_px``) otherwise; the ``*_k`` factors multiply the noise estimates;
    ``noise_window``, ``noise_update_every``, ``scatter_baseline`` and ``min_samples`` count
    valid samples; times in s. Defaults: tuned once on simulated recordings (tuning
    seeds of ``bench/gaze_detectors.py --tune``), the same for every tracker.
    """

    step_k: float = 3.0
    dispersion_k: float = 3.5
    settle_k: float = 2.0
    settle_time_s: float = 0.01
    step_floor_deg: float = 0.04
    step_floor_px: float = 1.5
    dispersion_floor_deg: float = 0.1
    dispersion_floor_px: float = 4.0
    noise_init_deg: float = 0.1
    noise_init_px: float = 4.0
    noise_window: int = 64
    noise_update_every: int = 16
    scatter_baseline: int = 8
    min_samples: int = 2
    min_duration_s: float = 0.0
    max_gap_s: float = 0.1
    onset_k: float = -0.5
    decision_delay_samples: int = 1

    def __post_init__(self) -> None:
        positive = ("step_k", "dispersion_k", "settle_k", "step_floor_deg", "step_floor_px",
                    "dispersion_floor_deg", "dispersion_floor_px", "noise_init_deg",
                    "noise_init_px", "max_gap_s")  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"FixationConfig.{name} must be a finite number > 0, got {value!r}"
                )
        if not (math.isfinite(self.settle_time_s) and self.settle_time_s >= 0):
            raise ValueError(
                f"FixationConfig.settle_time_s must be >= 0, got {self.settle_time_s!r}"
            )
        if not (math.isfinite(self.min_duration_s) and self.min_duration_s >= 0):
            raise ValueError(
                f"FixationConfig.min_duration_s must be >= 0, got {self.min_duration_s!r}"
            )
        if not (isinstance(self.onset_k, int | float) and math.isfinite(self.onset_k)):
            raise ValueError(f"FixationConfig.onset_k must be finite, got {self.onset_k!r}")
        if self.decision_delay_samples not in (0, 1) or isinstance(
            self.decision_delay_samples, bool
        ):
            raise ValueError(
                "FixationConfig.decision_delay_samples must be 0 or 1, "
                f"got {self.decision_delay_samples!r}"
            )
        ints = (("noise_window", 1), ("noise_update_every", 1), ("scatter_baseline", 1),
                ("min_samples", 1))  # fmt: skip
        for name, lo in ints:
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= lo):
                raise ValueError(f"FixationConfig.{name} must be an int >= {lo}, got {value!r}")


@dataclass(frozen=True, slots=True)
class FixationEstimate:
    """The filter's output for one sample: the window centroid (screen px; NaN when lost),
    whether the gaze is fixating, how long the current window has lasted (s), and the
    sample's online label. ``prev_label``/``prev_t_s``: the final label (module docstring,
    rule 5) of the previous valid sample and its time, decided by this sample; None/NaN
    when this sample is lost or there was no previous valid sample."""

    x_px: float
    y_px: float
    fixating: bool
    duration_s: float
    label: Label
    prev_label: Label | None = None
    prev_t_s: float = math.nan


class _Units:
    """Squared-distance scale and thresholds for the chosen unit (deg or px)."""

    def __init__(self, config: FixationConfig, geometry: ScreenGeometry | None) -> None:
        self.geometry = geometry
        if geometry is None:
            step_floor, disp_floor, init = (
                config.step_floor_px,
                config.dispersion_floor_px,
                config.noise_init_px,
            )
        else:
            step_floor, disp_floor, init = (
                config.step_floor_deg,
                config.dispersion_floor_deg,
                config.noise_init_deg,
            )
            cm_per_px = 0.5 * (geometry.cm_per_px_x + geometry.cm_per_px_y)
            # scale^2 = k2 / (d^2 + x_cm^2 + y_cm^2) (deg^2 per px^2), see deg_per_px_at
            self.k2 = (_RAD_TO_DEG * cm_per_px) * (_RAD_TO_DEG * cm_per_px)
            self.d2 = geometry.distance_cm * geometry.distance_cm
            self.cx = geometry.width_px / 2.0
            self.cy = geometry.height_px / 2.0
            self.cmx = geometry.cm_per_px_x
            self.cmy = geometry.cm_per_px_y
        self.step_k2 = config.step_k * config.step_k
        self.settle_k2 = config.settle_k * config.settle_k
        self.disp_k2 = config.dispersion_k * config.dispersion_k
        self.onset_k = config.onset_k
        self.onset_k2 = config.onset_k * config.onset_k
        self.step_floor2 = step_floor * step_floor
        self.disp_floor2 = disp_floor * disp_floor
        self.noise_init2 = init * init


class FixationFilter:
    """The online filter. ``push()`` one sample at a time (plain floats, O(1), no numpy).

    Example::

        f = FixationFilter(FixationConfig())
        est = f.push(0.0, 512.0, 384.0, True)
    """

    __slots__ = ("config", "geometry", "_u", "_ring", "_nsteps", "_s2", "_sx", "_sy",
                 "_sx0", "_sy0", "_n", "_t_start", "_t_prev", "_t_last", "_x_prev",
                 "_y_prev", "_have_prev", "_dring", "_ndev", "_d2", "_hx", "_hy",
                 "_nvalid", "_settled", "_ox", "_oy", "_o_ok", "_prev_fix")  # fmt: skip

    def __init__(
        self, config: FixationConfig | None = None, *, geometry: ScreenGeometry | None = None
    ):
        self.config = config if config is not None else FixationConfig()
        self.geometry = geometry
        self._u = _Units(self.config, geometry)
        self._ring = [0.0] * self.config.noise_window
        self._dring = [0.0] * self.config.noise_window
        self._hx = [0.0] * self.config.scatter_baseline
        self._hy = [0.0] * self.config.scatter_baseline
        self.reset()

    def reset(self) -> None:
        """Forget everything (window, noise estimate, running sums)."""
        self._nsteps = 0
        self._s2 = self._u.noise_init2
        self._ndev = 0
        self._d2 = self._u.noise_init2
        self._nvalid = 0  # valid samples since reset
        self._sx = 0.0  # global running sums of valid x, y (see module docstring)
        self._sy = 0.0
        self._sx0 = 0.0  # the running sums just before the window's first sample
        self._sy0 = 0.0
        self._n = 0  # samples in the window
        self._t_start = 0.0
        self._t_prev = -math.inf  # time of the previous valid sample
        self._t_last = -math.inf  # time of the previous sample of any kind
        self._x_prev = 0.0
        self._y_prev = 0.0
        self._have_prev = False
        self._settled = False  # the window has had a settled step (rule 4)
        self._ox = 0.0  # previous valid sample's offset from the centroid before it (px)
        self._oy = 0.0
        self._o_ok = False  # ... which joined its window (rule 5)
        self._prev_fix = False  # the previous valid sample's online label was fixation

    @property
    def noise(self) -> float:
        """The current step-noise estimate ``s`` (deg with a geometry, else px)."""
        return math.sqrt(self._s2)

    @property
    def scatter(self) -> float:
        """The current scatter estimate ``q`` (deg with a geometry, else px)."""
        return math.sqrt(self._d2)

    def push_sample(self, sample: GazeSample) -> FixationEstimate:
        """Feed a :class:`~app.devices.base.GazeSample` (valid = both eyes tracked)."""
        return self.push(
            sample.t_s, sample.x_px, sample.y_px, sample.left_valid and sample.right_valid
        )

    def push(self, t_s: float, x_px: float, y_px: float, valid: bool = True) -> FixationEstimate:
        """Feed one sample (time s, screen px, tracker validity) and get the estimate."""
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"timestamp must be finite, got {t_s!r}")
        if t_s < self._t_last:
            raise ValueError(f"timestamps must not decrease: {t_s!r} after {self._t_last!r}")
        self._t_last = t_s
        x = float(x_px)
        y = float(y_px)
        if not (valid and math.isfinite(x) and math.isfinite(y)):
            return FixationEstimate(math.nan, math.nan, False, 0.0, "lost")
        u = self._u
        cfg = self.config
        if u.geometry is None:
            scale2 = 1.0
        else:
            xc = (x - u.cx) * u.cmx
            yc = (y - u.cy) * u.cmy
            scale2 = u.k2 / (u.d2 + xc * xc + yc * yc)
        brk = True
        revise = False  # rule 5: the previous valid sample was a saccade onset
        ox = oy = 0.0
        s2 = self._s2
        d2 = self._d2
        cfg_w = cfg.noise_window
        every = cfg.noise_update_every
        # scatter: distance to the mean of the previous L valid samples (rule 1)
        L = cfg.scatter_baseline
        nv = self._nvalid
        j = nv % L
        if nv >= L:
            ex = x - (self._sx - self._hx[j]) / L
            ey = y - (self._sy - self._hy[j]) / L
            dev2 = (ex * ex + ey * ey) * scale2
            dring = self._dring
            dring[self._ndev % cfg_w] = dev2
            self._ndev += 1
            c = self._ndev
            if c <= every or c % every == 0:
                vals = sorted(dring) if c >= cfg_w else sorted(dring[:c])
                self._d2 = vals[(len(vals) - 1) // 2]
        self._hx[j] = self._sx
        self._hy[j] = self._sy
        self._nvalid = nv + 1
        if self._have_prev and t_s - self._t_prev <= cfg.max_gap_s:
            dx = x - self._x_prev
            dy = y - self._y_prev
            step2 = (dx * dx + dy * dy) * scale2
            if step2 <= max(u.step_k2 * s2, u.step_floor2):
                n = self._n
                ex = x - (self._sx - self._sx0) / n
                ey = y - (self._sy - self._sy0) / n
                brk = (ex * ex + ey * ey) * scale2 > max(u.disp_k2 * d2, u.disp_floor2)
                if not brk:
                    ox, oy = ex, ey
                    if step2 <= u.settle_k2 * s2:
                        self._settled = True
            elif self._prev_fix and self._o_ok and cfg.decision_delay_samples:
                a = (self._ox * dx + self._oy * dy) * scale2  # projection * |step| (deg^2)
                r2 = u.onset_k2 * d2 * step2
                revise = (a > 0.0 and a * a > r2) if u.onset_k >= 0 else (a >= 0.0 or a * a < r2)
            # record the step for the noise estimate (after it was used: strictly causal)
            ring = self._ring
            ring[self._nsteps % cfg_w] = step2
            self._nsteps += 1
            c = self._nsteps
            if c <= every or c % every == 0:
                vals = sorted(ring) if c >= cfg_w else sorted(ring[:c])
                self._s2 = vals[(len(vals) - 1) // 2]
        prev_label: Label | None = None
        prev_t = math.nan
        if self._have_prev:
            prev_t = self._t_prev
            prev_label = "saccade" if revise or not self._prev_fix else "fixation"
        self._ox = ox
        self._oy = oy
        self._o_ok = not brk
        if brk:
            self._sx0 = self._sx
            self._sy0 = self._sy
            self._n = 0
            self._t_start = t_s
            self._settled = False
        self._sx += x
        self._sy += y
        self._n += 1
        self._have_prev = True
        self._t_prev = t_s
        self._x_prev = x
        self._y_prev = y
        n = self._n
        dur = t_s - self._t_start
        settled = self._settled or dur >= cfg.settle_time_s
        fixating = settled and n >= cfg.min_samples and dur >= cfg.min_duration_s
        self._prev_fix = fixating
        return FixationEstimate(
            (self._sx - self._sx0) / n,
            (self._sy - self._sy0) / n,
            fixating,
            dur,
            "fixation" if fixating else "saccade",
            prev_label,
            prev_t,
        )


# ---- batch twin ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Per-sample outputs of :func:`filter_recording` (arrays of the input's length):
    final label codes (:data:`FIXATION`, :data:`SACCADE`, :data:`LOST`; after the decision
    delay, rule 5), window centroid (screen px, NaN when lost), window duration (s, 0 when
    lost) and the online labels (``push().label``, before rule 5)."""

    labels: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    duration_s: np.ndarray
    labels_online: np.ndarray

    @property
    def label_names(self) -> np.ndarray:
        return np.asarray(LABEL_NAMES, dtype=object)[self.labels]


def _lower_median_schedule(step2: np.ndarray, init2: float, window: int, every: int) -> np.ndarray:
    """The noise estimate s^2 in force *before* each step (rule 1), as push() computes it."""
    m = step2.size
    out = np.full(m, init2)
    if m == 0:
        return out
    # update counts c (1-based: after recording step c): c <= every, or c a multiple of every
    counts = np.concatenate(
        (np.arange(1, min(every, m) + 1), np.arange(2 * every, m + 1, every))
    ).astype(np.int64)
    values = np.empty(counts.size)
    small = counts < window
    for j in np.flatnonzero(small):  # at most every + window / every of them
        c = int(counts[j])
        values[j] = np.sort(step2[:c])[(c - 1) // 2]
    big = counts[~small]
    if big.size:
        rows = np.lib.stride_tricks.sliding_window_view(step2, window)[big - window]
        k = (window - 1) // 2
        values[~small] = np.partition(rows, k, axis=1)[:, k]
    # step k (0-based) sees the latest update with count <= k: count k itself while
    # k <= every, else the last multiple of every (index arithmetic over ``counts``)
    k = np.arange(1, m)
    idx = np.where(k <= every, k - 1, every + k // every - 2)
    out[1:] = values[idx]
    return out


def _check_inputs(t_s, x_px, y_px, valid):
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x_px, dtype=float)
    y = np.asarray(y_px, dtype=float)
    if t.ndim != 1 or x.shape != t.shape or y.shape != t.shape:
        raise ValueError(
            f"t_s, x_px, y_px must be 1-D of one length, got {t.shape}, {x.shape}, {y.shape}"
        )
    if valid is None:
        v = np.ones(t.shape, dtype=bool)
    else:
        v = np.asarray(valid, dtype=bool)
        if v.shape != t.shape:
            raise ValueError(f"valid must have the shape of t_s {t.shape}, got {v.shape}")
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"timestamp must be finite, got {t[bad]!r} at index {bad}")
    if t.size > 1 and np.any(np.diff(t) < 0):
        bad = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
        raise ValueError(
            f"timestamps must not decrease: {t[bad]!r} after {t[bad - 1]!r} at index {bad}"
        )
    v = v & np.isfinite(x) & np.isfinite(y)
    return t, x, y, v


def filter_recording(
    t_s,
    x_px,
    y_px,
    valid=None,
    *,
    config: FixationConfig | None = None,
    geometry: ScreenGeometry | None = None,
) -> BatchResult:
    """Run the filter over a whole recording at once (vectorized; same results as pushing
    every sample into a fresh :class:`FixationFilter`). ``valid`` defaults to all True;
    NaN coordinates count as invalid either way."""
    cfg = config if config is not None else FixationConfig()
    u = _Units(cfg, geometry)
    t_all, x_all, y_all, v_all = _check_inputs(t_s, x_px, y_px, valid)
    n_all = t_all.size
    labels = np.full(n_all, LOST, dtype=np.uint8)
    ex_all = np.full(n_all, np.nan)
    ey_all = np.full(n_all, np.nan)
    dur_all = np.zeros(n_all)
    vi = np.flatnonzero(v_all)
    n = vi.size
    if n == 0:
        return BatchResult(labels, ex_all, ey_all, dur_all, labels.copy())
    t, x, y = t_all[vi], x_all[vi], y_all[vi]
    if geometry is None:
        scale2 = np.ones(n)
    else:
        xc = (x - u.cx) * u.cmx
        yc = (y - u.cy) * u.cmy
        scale2 = u.k2 / (u.d2 + xc * xc + yc * yc)
    # steps (rule 1) and hard breaks (gap, step)
    has_step = np.zeros(n, dtype=bool)
    has_step[1:] = (t[1:] - t[:-1]) <= cfg.max_gap_s
    step_idx = np.flatnonzero(has_step)
    dx = x[step_idx] - x[step_idx - 1]
    dy = y[step_idx] - y[step_idx - 1]
    step2 = (dx * dx + dy * dy) * scale2[step_idx]
    s2_steps = _lower_median_schedule(
        step2, u.noise_init2, cfg.noise_window, cfg.noise_update_every
    )
    brk = np.ones(n, dtype=bool)
    step_brk = step2 > np.maximum(u.step_k2 * s2_steps, u.step_floor2)
    brk[step_idx] = step_brk
    # global running sums, accumulated in order (np.cumsum is sequential, as in push())
    sx = np.cumsum(x)
    sy = np.cumsum(y)
    sx_before = np.concatenate(([0.0], sx[:-1]))  # sum just before each sample
    sy_before = np.concatenate(([0.0], sy[:-1]))
    # scatter estimate (rule 1): distance to the mean of the previous L valid samples
    L = cfg.scatter_baseline
    d2_used = np.full(n, u.noise_init2)
    if n > L:
        k = np.arange(L, n)
        dvx = x[k] - (sx_before[k] - sx_before[k - L]) / L
        dvy = y[k] - (sy_before[k] - sy_before[k - L]) / L
        dev2 = (dvx * dvx + dvy * dvy) * scale2[k]
        d2_used[L:] = _lower_median_schedule(
            dev2, u.noise_init2, cfg.noise_window, cfg.noise_update_every
        )
    disp_thr2 = np.full(n, np.inf)
    disp_thr2[step_idx] = np.maximum(u.disp_k2 * d2_used[step_idx], u.disp_floor2)
    idx = np.arange(n)
    # dispersion breaks, resolved segment by segment: in each segment only the first failing
    # sample is certain to be a break; it starts a new segment checked on the next pass
    start = np.maximum.accumulate(np.where(brk, idx, 0))
    todo = np.flatnonzero(~brk)  # samples whose window start may still change
    st = start[todo]
    while todo.size:
        cnt = (todo - st).astype(float)
        ex = x[todo] - (sx_before[todo] - sx_before[st]) / cnt
        ey = y[todo] - (sy_before[todo] - sy_before[st]) / cnt
        fail = (ex * ex + ey * ey) * scale2[todo] > disp_thr2[todo]
        if not fail.any():
            break
        fs = st[fail]
        first = np.ones(fs.size, dtype=bool)
        first[1:] = fs[1:] != fs[:-1]
        new = todo[fail][first]
        brk[new] = True
        # next pass: the samples after a new break, whose window now starts there
        pos = np.searchsorted(new, todo, side="right") - 1
        cand = np.where(pos >= 0, new[np.maximum(pos, 0)], -1)
        keep = (cand > st) & (cand != todo)
        todo = todo[keep]
        st = cand[keep]
    start = np.maximum.accumulate(np.where(brk, idx, 0))
    cnt = idx - start + 1
    dur = t - t[start]
    # rule 4: settled once a step within the window (after its first sample) was small
    small = np.zeros(n, dtype=bool)
    small[step_idx] = step2 <= u.settle_k2 * s2_steps
    small &= ~brk
    cs_small = np.cumsum(small)
    settled = ((cs_small - cs_small[start]) > 0) | (dur >= cfg.settle_time_s)
    fix = settled & (cnt >= cfg.min_samples) & (dur >= cfg.min_duration_s)
    labels[vi] = np.where(fix, FIXATION, SACCADE).astype(np.uint8)
    online = labels.copy()
    if cfg.decision_delay_samples:
        # rule 5: sample k breaks by a step, k-1 was a fixation sample that joined its window
        ks = step_idx[step_brk]
        ks = ks[fix[ks - 1] & ~brk[ks - 1]]
        j = ks - 1
        nb = (j - start[j]).astype(float)  # samples in the window before j
        ox = x[j] - (sx_before[j] - sx_before[start[j]]) / nb
        oy = y[j] - (sy_before[j] - sy_before[start[j]]) / nb
        sdx = x[ks] - x[j]
        sdy = y[ks] - y[j]
        st2 = (sdx * sdx + sdy * sdy) * scale2[ks]
        a = (ox * sdx + oy * sdy) * scale2[ks]
        r2 = u.onset_k2 * d2_used[ks] * st2
        pos, neg = (a > 0.0) & (a * a > r2), (a >= 0.0) | (a * a < r2)
        revise = pos if u.onset_k >= 0 else neg
        labels[vi[j[revise]]] = SACCADE
    cntf = cnt.astype(float)
    ex_all[vi] = (sx - sx_before[start]) / cntf
    ey_all[vi] = (sy - sy_before[start]) / cntf
    dur_all[vi] = dur
    return BatchResult(labels, ex_all, ey_all, dur_all, online)


def label_recording(
    t_s,
    x_px,
    y_px,
    valid=None,
    *,
    config: FixationConfig | None = None,
    geometry: ScreenGeometry | None = None,
) -> np.ndarray:
    """Label every sample of a recording: uint8 codes (:data:`FIXATION` 0, :data:`SACCADE`
    1, :data:`LOST` 2; names in :data:`LABEL_NAMES`): the final labels (rule 5), exactly
    those that ``push()`` reports (each valid sample's ``prev_label`` from the next valid
    push, the last valid sample's own ``label``; see :func:`final_labels_of`)."""
    return filter_recording(t_s, x_px, y_px, valid, config=config, geometry=geometry).labels


def final_labels_of(estimates) -> list[Label]:
    """The final labels (rule 5) of a pushed sequence of :class:`FixationEstimate`: a valid
    sample's is the next valid estimate's ``prev_label``; the last valid sample, with no
    successor yet, keeps its online label (its decision is still pending)."""
    out: list[Label] = [e.label for e in estimates]
    last = -1
    for i, e in enumerate(estimates):
        if e.label == "lost":
            continue
        if last >= 0 and e.prev_label is not None:
            out[last] = e.prev_label
        last = i
    return out


class TrackingLossMonitor:
    """The SPEC's tracking-loss rule: the eyes count as lost once no valid sample came for
    more than ``max_untracked_s`` (0.75 s); confidence must then be 0 until a valid sample
    returns. Before the first valid sample, tracking is lost."""

    __slots__ = ("max_untracked_s", "_t_valid")

    def __init__(self, *, max_untracked_s: float = 0.75) -> None:
        if not (math.isfinite(max_untracked_s) and max_untracked_s > 0):
            raise ValueError(f"max_untracked_s must be > 0, got {max_untracked_s!r}")
        self.max_untracked_s = max_untracked_s
        self._t_valid = -math.inf

    def update(self, t_s: float, valid: bool) -> bool:
        """Record a sample; return True while tracking counts as lost."""
        if valid:
            self._t_valid = t_s
        return self.lost(t_s)

    def lost(self, t_s: float) -> bool:
        """True if more than ``max_untracked_s`` passed since the last valid sample."""
        return t_s - self._t_valid > self.max_untracked_s

    def reset(self) -> None:
        self._t_valid = -math.inf
