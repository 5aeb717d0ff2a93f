"""The batch twin of the fixation filter: a whole recording at once, vectorized, with
bit-identical results to pushing every sample into a fresh
:class:`~app.gaze.fixation.FixationFilter` (rule: :mod:`app.gaze.fixation`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.gaze.fixation.params import (
    FIXATION,
    LABEL_NAMES,
    LOST,
    SACCADE,
    SPEED_HISTORY,
    FixationConfig,
    Label,
    UnitScales,
)
from app.gaze.geometry import ScreenGeometry


@dataclass(frozen=True, slots=True)
class BatchResult:
    """Per-sample outputs of :func:`filter_recording` (arrays of the input's length):
    final label codes (:data:`FIXATION`, :data:`SACCADE`, :data:`LOST`; after the decision
    delay, rule 6), window centroid (screen px, NaN when lost), window duration (s, 0 when
    lost) and the online labels (``push().label``, before rule 6)."""

    labels: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    duration_s: np.ndarray
    labels_online: np.ndarray

    @property
    def label_names(self) -> np.ndarray:
        return np.asarray(LABEL_NAMES, dtype=object)[self.labels]


def lower_median_schedule(values: np.ndarray, init2: float, window: int, every: int) -> np.ndarray:
    """The running estimate in force *before* each record, as ``push()`` computes it: the
    lower median of the last ``window`` records, recomputed after each of the first
    ``every`` records and after every ``every``-th one; ``init2`` before any record."""
    m = values.size
    out = np.full(m, init2)
    if m == 0:
        return out
    # update counts c (1-based: after recording c): c <= every, or c a multiple of every
    counts = np.concatenate(
        (np.arange(1, min(every, m) + 1), np.arange(2 * every, m + 1, every))
    ).astype(np.int64)
    medians = np.empty(counts.size)
    small = counts < window
    for j in np.flatnonzero(small):  # at most every + window / every of them
        c = int(counts[j])
        medians[j] = np.sort(values[:c])[(c - 1) // 2]
    big = counts[~small]
    if big.size:
        view = np.lib.stride_tricks.sliding_window_view(values, window)
        k = (window - 1) // 2
        out_big = np.empty(big.size)
        chunk = max(1, (1 << 20) // window)  # bounded copies (~8 MB), whatever the length
        for a in range(0, big.size, chunk):
            rows = view[big[a : a + chunk] - window]  # a copy: partitioned in place
            rows.partition(k, axis=1)
            out_big[a : a + chunk] = rows[:, k]
        medians[~small] = out_big
    # record k (0-based) sees the latest update with count <= k: count k itself while
    # k <= every, else the last multiple of every (index arithmetic over ``counts``)
    k = np.arange(1, m)
    idx = np.where(k <= every, k - 1, every + k // every - 2)
    out[1:] = medians[idx]
    return out


def _beyond(a: np.ndarray, k: float, r2: np.ndarray) -> np.ndarray:
    """Rule 6's onset test: projection * |step| ``a`` beyond ``k`` x scatter (``r2`` its
    square times |step|^2), in squared terms."""
    if k >= 0:
        return (a > 0.0) & (a * a > r2)
    return (a >= 0.0) | (a * a < r2)


def _long_span_saccades(t, x, y, scale2, ref, seg0, s2, si, fast_all, labels, vi, cfg, u):
    """Rule 6's long span: where sample k's speed spans one interval (its reference is the
    sample j before it), its speed over >= ``long_span_s`` (reaching back past j) is
    recorded against its own running-median noise; if it is fast by rule 4's test while
    the noise set k's saccade threshold and k is not fast by its own speeds, j's final
    label is ``saccade``."""
    n = t.size
    idx = np.arange(n)
    ks = si[ref[si] == si - 1]  # k's main speed spans the one interval before it
    ref_l = np.searchsorted(t, t[ks] - cfg.long_span_s, side="right") - 1
    ref_l = np.maximum(ref_l, np.maximum(seg0[ks], idx[ks] - SPEED_HISTORY))
    past = ref_l < ks - 1
    ks, ref_l = ks[past], ref_l[past]
    dt = t[ks] - t[ref_l]
    dx = x[ks] - x[ref_l]
    dy = y[ks] - y[ref_l]
    speed2_l = (dx * dx + dy * dy) * scale2[ks] / (dt * dt)
    s2_l = lower_median_schedule(speed2_l, u.speed_init2, cfg.noise_window, cfg.noise_update_every)
    s2_all = np.zeros(n)
    s2_all[si] = s2
    noise_set = u.saccade_k2 * s2_all[ks] > u.saccade_floor2
    fast = speed2_l > np.maximum(u.saccade_k2 * s2_l, u.saccade_floor2)
    labels[vi[ks[fast & noise_set & ~fast_all[ks]] - 1]] = SACCADE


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
    u = UnitScales(cfg, geometry)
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
    idx = np.arange(n)
    win, every = cfg.noise_window, cfg.noise_update_every
    # rule 1: segments (a gap longer than max_gap_s starts one)
    seg_start = np.ones(n, dtype=bool)
    seg_start[1:] = (t[1:] - t[:-1]) > cfg.max_gap_s
    seg0 = np.maximum.accumulate(np.where(seg_start, idx, 0))
    # rule 2: speed against the latest sample >= speed_span_s back (else the oldest kept)
    ref = np.searchsorted(t, t - cfg.speed_span_s, side="right") - 1
    ref = np.maximum(ref, np.maximum(seg0, idx - SPEED_HISTORY))
    dt = t - t[ref]
    has_speed = ~seg_start & (dt > 0.0)
    si = np.flatnonzero(has_speed)
    ddx = x[si] - x[ref[si]]
    ddy = y[si] - y[ref[si]]
    dts = dt[si]
    speed2 = (ddx * ddx + ddy * ddy) * scale2[si] / (dts * dts)
    s2 = lower_median_schedule(speed2, u.speed_init2, win, every)
    threshold2 = np.maximum(u.saccade_k2 * s2, u.saccade_floor2)
    fast = speed2 > threshold2
    # rule 5: at rest below both the noise multiple and a fraction of the threshold
    calm_s = speed2 <= np.minimum(u.settle_k2 * s2, u.settle_ratio2 * threshold2)
    ref_short = ref  # the reference of the shorter of the two spans (rule 6)
    if u.onset_span:
        # rules 4-5 over the shorter onset span too, with its own noise estimate
        ref_short = np.searchsorted(t, t - cfg.onset_span_s, side="right") - 1
        ref_short = np.maximum(ref_short, np.maximum(seg0, idx - SPEED_HISTORY))
        ref_o = ref_short[si]
        dto = t[si] - t[ref_o]
        oi = np.flatnonzero(dto > 0.0)
        odx = x[si[oi]] - x[ref_o[oi]]
        ody = y[si[oi]] - y[ref_o[oi]]
        speed2_o = (odx * odx + ody * ody) * scale2[si[oi]] / (dto[oi] * dto[oi])
        s2_o = lower_median_schedule(speed2_o, u.speed_init2, win, every)
        threshold2_o = np.maximum(u.saccade_k2 * s2_o, u.saccade_floor2)
        fast[oi] |= speed2_o > threshold2_o
        calm_s[oi] &= speed2_o <= np.minimum(u.settle_k2 * s2_o, u.settle_ratio2 * threshold2_o)
    fast_all = np.zeros(n, dtype=bool)
    fast_all[si] = fast
    event = seg_start | fast_all
    calm = np.zeros(n, dtype=bool)
    calm[si] = calm_s & ~fast
    # rule 4: at close sample intervals, a fast sample after a window sample is an event
    # only if the next valid sample is fast too (or starts a segment) or comes late
    tentative = np.zeros(n, dtype=bool)
    if cfg.event_confirm_within_s > 0.0 and cfg.decision_delay_samples and n > 1:
        close = (t[1:] - t[:-1]) < cfg.event_confirm_within_s  # sample i+1 after i
        tentative[1:] = fast_all[1:] & ~event[:-1] & close
        refuted = np.zeros(n, dtype=bool)
        refuted[:-1] = tentative[:-1] & ~event[1:] & close
        event &= ~refuted
    # global running sums, accumulated in order (np.cumsum is sequential, as in push())
    sx = np.cumsum(x)
    sy = np.cumsum(y)
    sx_before = np.concatenate(([0.0], sx[:-1]))
    sy_before = np.concatenate(([0.0], sy[:-1]))
    # rule 3: scatter, the distance to the mean of the previous L valid samples
    L = cfg.scatter_baseline
    d2_used = np.full(n, u.scatter_init2)
    if n > L:
        k = np.arange(L, n)
        dvx = x[k] - (sx_before[k] - sx_before[k - L]) / L
        dvy = y[k] - (sy_before[k] - sy_before[k - L]) / L
        dev2 = (dvx * dvx + dvy * dvy) * scale2[k]
        d2_used[L:] = lower_median_schedule(dev2, u.scatter_init2, win, every)
    # rules 4-5: the window holds the samples after the latest event
    last_ev = np.maximum.accumulate(np.where(event, idx, 0))
    restless = ~calm  # events and window samples that were not calm
    t_restless = t[np.maximum.accumulate(np.where(restless, idx, 0))]
    calm_long = calm & ((t - t_restless) >= cfg.settle_calm_s)
    # rule 6: a calm sample settles the window only if the next valid sample is not
    # restless (has a speed and is not calm); without the delay, at once
    confirmed = calm_long.copy()
    if cfg.decision_delay_samples:
        confirmed[:-1] &= ~(has_speed[1:] & ~calm[1:])
    cs_conf = np.cumsum(confirmed)
    before = (cs_conf - confirmed - cs_conf[last_ev]) > 0  # confirmed earlier in the window
    timed = (t - t[last_ev]) >= cfg.settle_time_s
    fix = ~event & (before | calm_long | timed)
    labels[vi] = np.where(fix, FIXATION, SACCADE).astype(np.uint8)
    online = labels.copy()
    online[vi[tentative]] = SACCADE  # its event status waits for the next sample
    unconfirmed = fix & ~(before | confirmed | timed)
    labels[vi[unconfirmed]] = SACCADE
    if cfg.decision_delay_samples:
        # rule 6: sample k is a speed event, its predecessor j a fixation sample that
        # joined a window with samples before it
        ks = si[fast]
        j = ks - 1
        ok = fix[j] & (j - last_ev[j] >= 2)
        ks, j = ks[ok], j[ok]
        nb = (j - last_ev[j] - 1).astype(float)  # samples in the window before j
        ox = x[j] - (sx_before[j] - sx[last_ev[j]]) / nb
        oy = y[j] - (sy_before[j] - sy[last_ev[j]]) / nb
        sdx = x[ks] - x[j]
        sdy = y[ks] - y[j]
        st2 = (sdx * sdx + sdy * sdy) * scale2[ks]
        a = (ox * sdx + oy * sdy) * scale2[ks]
        s2_all = np.zeros(n)
        s2_all[si] = s2
        noise_set = u.saccade_k2 * s2_all[ks] > u.saccade_floor2  # else the floor did
        speed2_all = np.zeros(n)
        speed2_all[si] = speed2
        # where the floor did and j's speed spans its predecessor alone: j moved too
        moved = (ref[j] != j - 1) | (speed2_all[j] >= u.onset_move_k2 * s2_all[j])
        # where the floor did but k's shorter span reaches back past j, the eye had moved
        # for more than one interval when caught: onset_k_caught_late
        caught_late = ref_short[ks] != j
        revise = np.where(
            noise_set,
            _beyond(a, u.onset_k, u.onset_k2 * d2_used[ks] * st2),
            np.where(
                caught_late,
                _beyond(a, u.onset_late_k, u.onset_late_k2 * d2_used[ks] * st2),
                _beyond(a, u.onset_floor_k, u.onset_floor_k2 * d2_used[ks] * st2) & moved,
            ),
        )
        labels[vi[j[revise]]] = SACCADE
    if u.long_span:
        _long_span_saccades(t, x, y, scale2, ref, seg0, s2, si, fast_all, labels, vi, cfg, u)
    cnt = (idx - last_ev).astype(float)
    in_win = ~event
    cx = np.where(in_win, (sx - sx[last_ev]) / np.where(in_win, cnt, 1.0), x)
    cy = np.where(in_win, (sy - sy[last_ev]) / np.where(in_win, cnt, 1.0), y)
    first = np.minimum(last_ev + 1, n - 1)
    # a tentative event sample's estimate is the window with it (push() cannot know yet)
    ti = np.flatnonzero(tentative)
    if ti.size:
        le = last_ev[ti - 1]
        cnt_t = (ti - le).astype(float)
        cx[ti] = (sx[ti] - sx[le]) / cnt_t
        cy[ti] = (sy[ti] - sy[le]) / cnt_t
        in_win = in_win.copy()
        in_win[ti] = True
        first[ti] = le + 1
    ex_all[vi] = cx
    ey_all[vi] = cy
    dur_all[vi] = np.where(in_win, t - t[first], 0.0)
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
    1, :data:`LOST` 2; names in :data:`LABEL_NAMES`): the final labels (rule 6), exactly
    those that ``push()`` reports (each valid sample's ``prev_label`` from the next valid
    push, the last valid sample's own ``label``; see :func:`final_labels_of`)."""
    return filter_recording(t_s, x_px, y_px, valid, config=config, geometry=geometry).labels


def final_labels_of(estimates) -> list[Label]:
    """The final labels (rule 6) of a pushed sequence of :class:`FixationEstimate`: a valid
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


__all__ = [
    "FIXATION",
    "LOST",
    "SACCADE",
    "BatchResult",
    "filter_recording",
    "final_labels_of",
    "label_recording",
    "lower_median_schedule",
]
