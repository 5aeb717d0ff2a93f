"""The fixation filter: its rules, online == batch bit for bit, any rate, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.gaze.fixation import (
    FIXATION,
    LABEL_NAMES,
    LOST,
    SACCADE,
    FixationConfig,
    FixationFilter,
    filter_recording,
    final_labels_of,
    label_recording,
)
from app.gaze.geometry import ScreenGeometry

GEO = ScreenGeometry(width_px=1920, height_px=1080, width_cm=53.0, height_cm=30.0, distance_cm=60.0)


def push_all(t, x, y, v, *, config=None, geometry=None):
    f = FixationFilter(config or FixationConfig(), geometry=geometry)
    return [
        f.push(a, b, c, d)
        for a, b, c, d in zip(t.tolist(), x.tolist(), y.tolist(), v.tolist(), strict=True)
    ]


def fixation_recording(rng, *, n=3000, rate_hz=500.0, noise_px=3.0, dwell=100):
    """Fixations of ``dwell`` samples joined by instantaneous jumps (the onsets)."""
    t = np.arange(n) / rate_hz
    centres = rng.uniform(100, 1800, size=(n // dwell + 1, 2))
    pos = np.repeat(centres, dwell, axis=0)[:n]
    x = pos[:, 0] + rng.normal(0, noise_px, n)
    y = pos[:, 1] + rng.normal(0, noise_px, n)
    return t, x, y, np.ones(n, dtype=bool), np.arange(n) % dwell == 0


def settled_after(onsets, t, delay_s):
    """Samples at least ``delay_s`` after the latest onset (and not onsets)."""
    idx = np.maximum.accumulate(np.where(onsets, np.arange(t.size), 0))
    return (t - t[idx] >= delay_s) & ~onsets


# ---- the rules ------------------------------------------------------------------------


def test_stable_fixations_are_fixations_and_jumps_are_saccades():
    rng = np.random.default_rng(1)
    t, x, y, v, onsets = fixation_recording(rng)
    lab = label_recording(t, x, y, v, geometry=GEO)
    assert np.all(lab[onsets] == SACCADE)
    # the speed is measured over speed_span_s, so a jump is fast until that long after it;
    # then the window settles at the first calm samples
    cfg = FixationConfig()
    late = settled_after(onsets, t, cfg.speed_span_s + cfg.settle_time_s)
    pre = np.roll(onsets, -1)  # the decision delay may make these onsets (rule 6)
    assert np.mean(lab[late & ~pre] == FIXATION) > 0.98  # rare noise events only
    early = settled_after(onsets, t, 0.0) & ~settled_after(onsets, t, cfg.speed_span_s)
    early[:100] = False  # the recording's start is no jump
    assert np.all(lab[early] == SACCADE)


def test_settling_keeps_a_slow_drift_after_the_jump_out_of_the_fixation():
    # after a jump the eye still moves (a saccade's slow tail, a post-saccadic wobble): too
    # slow to be a saccade, too fast to be at rest; not a fixation until the speed is as low
    # as the noise allows for settle_calm_s (settle_time_s is set long here)
    rate = 1000.0
    rng = np.random.default_rng(0)
    n_fix, n_glide, n_rest = 500, 30, 50
    t = np.arange(n_fix + n_glide + n_rest) / rate
    x = 100 + rng.normal(0, 0.5, t.size)
    y = 100 + rng.normal(0, 0.5, t.size)
    # speed noise ~100 px/s here: calm below 4 x that (400 px/s), a saccade above 750 px/s
    glide = 550.0 * np.arange(1, n_glide + 1) / rate  # 550 px/s: between the two
    x[n_fix:] += 300
    x[n_fix : n_fix + n_glide] += glide
    x[n_fix + n_glide :] += glide[-1]
    cfg = FixationConfig(settle_time_s=1.0, settle_speed_k=4.0)
    lab = label_recording(t, x, y, config=cfg)
    assert np.all(lab[n_fix : n_fix + n_glide] == SACCADE)
    first_fix = n_fix + int(np.flatnonzero(lab[n_fix:] == FIXATION)[0])
    assert first_fix <= n_fix + n_glide + 20  # at rest: settled once the span is past
    assert np.all(lab[first_fix:] == FIXATION)
    # with no settling rule (every non-event sample calm) the glide counts as fixation
    # (and no onset span: its 5 ms speed's noise alone lifts some glide samples over 750)
    loose = FixationConfig(
        settle_time_s=1.0, settle_speed_k=50.0, settle_calm_s=0.0, onset_span_s=0.0
    )
    lab = label_recording(t, x, y, config=loose)
    assert np.mean(lab[n_fix + 10 : n_fix + n_glide] == FIXATION) >= 0.8  # noise: some events


def test_estimate_is_the_window_centroid_and_duration_grows():
    f = FixationFilter(FixationConfig(settle_time_s=0.0))
    est = f.push(0.0, 100.0, 100.0, True)  # the first sample starts a segment: an event
    assert est.label == "saccade" and est.duration_s == 0.0
    for t, x, y in [(0.01, 100.0, 100.0), (0.02, 101.0, 99.0), (0.03, 99.0, 101.0)]:
        est = f.push(t, x, y, True)
    assert est.fixating and est.label == "fixation"
    assert est.x_px == pytest.approx(100.0) and est.y_px == pytest.approx(100.0)
    assert est.duration_s == pytest.approx(0.02)
    est = f.push(0.04, 600.0, 600.0, True)  # a saccade: the window restarts after it
    assert est.label == "saccade" and not est.fixating and est.duration_s == 0.0
    assert (est.x_px, est.y_px) == (600.0, 600.0)


def test_noise_estimate_adapts_to_noise_level():
    rng = np.random.default_rng(3)
    span = FixationConfig().speed_span_s
    for noise_px in (1.0, 20.0):
        t, x, y, v, onsets = fixation_recording(rng, noise_px=noise_px, dwell=400)
        f = FixationFilter()
        for a, b, c in zip(t, x, y, strict=True):
            f.push(a, b, c, True)
        # the distance between two independent 2-D Gaussian samples has median
        # sqrt(2 ln 2) * sqrt(2) * sigma ~ 1.665 sigma; over the span of 4 samples at 500 Hz
        assert f.speed_noise == pytest.approx(1.665 * noise_px / span, rel=0.35)
        lab = label_recording(t, x, y, v)
        assert np.mean(lab[settled_after(onsets, t, 0.05)] == FIXATION) > 0.97


def test_lost_samples_and_blinks():
    f = FixationFilter()
    for i in range(10):
        f.push(i * 0.01, 100.0, 100.0, True)
    assert f.push(0.10, math.nan, 100.0, True).label == "lost"
    lost = f.push(0.11, 100.0, 100.0, False)  # flagged invalid
    assert lost.label == "lost" and math.isnan(lost.x_px) and not lost.fixating
    # a short dropout is bridged: the fixation goes on
    est = f.push(0.12, 100.0, 100.0, True)
    assert est.label == "fixation" and est.duration_s == pytest.approx(0.11)
    # a blink longer than max_gap_s ends the fixation
    est = f.push(0.12 + 0.3, 100.0, 100.0, True)
    assert est.label == "saccade" and est.duration_s == 0.0


def test_bad_timestamps_are_refused():
    f = FixationFilter()
    f.push(1.0, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="must not decrease"):
        f.push(0.5, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="finite"):
        f.push(math.nan, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="index 2"):
        label_recording([0.0, 1.0, 0.5], [0, 0, 0], [0, 0, 0])


def test_config_validation():
    with pytest.raises(ValueError, match="saccade_speed_k"):
        FixationConfig(saccade_speed_k=0.0)
    with pytest.raises(ValueError, match="speed_span_s"):
        FixationConfig(speed_span_s=math.inf)
    with pytest.raises(ValueError, match="settle_calm_s"):
        FixationConfig(settle_calm_s=-0.001)
    with pytest.raises(ValueError, match="decision_delay_samples"):
        FixationConfig(decision_delay_samples=2)
    with pytest.raises(ValueError, match="onset_k"):
        FixationConfig(onset_k=math.nan)
    with pytest.raises(ValueError, match="onset_k_at_floor"):
        FixationConfig(onset_k_at_floor=math.inf)
    with pytest.raises(ValueError, match="noise_window"):
        FixationConfig(noise_window=0)
    with pytest.raises(ValueError, match="settle_threshold_ratio"):
        FixationConfig(settle_threshold_ratio=0.0)
    with pytest.raises(ValueError, match="event_confirm_within_s"):
        FixationConfig(event_confirm_within_s=-0.001)
    with pytest.raises(ValueError, match="onset_span_s"):
        FixationConfig(onset_span_s=-0.001)
    with pytest.raises(ValueError, match="onset_move_k"):
        FixationConfig(onset_move_k=math.nan)


@pytest.mark.parametrize("rate_hz", [30.0, 60.0, 120.0, 300.0, 500.0, 1000.0, 2000.0])
def test_any_rate(rate_hz):
    rng = np.random.default_rng(int(rate_hz))
    dwell = max(int(rate_hz * 0.3), 6)
    t, x, y, v, onsets = fixation_recording(rng, n=dwell * 20, rate_hz=rate_hz, dwell=dwell)
    res = filter_recording(t, x, y, v, geometry=GEO)
    online, lab = res.labels_online, res.labels
    assert np.all(online[onsets] == SACCADE) and np.all(lab[onsets] == SACCADE)
    late = settled_after(onsets, t, 0.05)
    assert np.mean(online[late] == FIXATION) > 0.97
    # rule 6 calls the sample before an (instantaneous) jump its onset; elsewhere it acts
    # only before the rare noise event, and at <= 125 Hz, where this noise sets the
    # saccade threshold, on the samples whose long span (28 ms) still holds the jump
    pre = np.roll(onsets, -1)
    if rate_hz <= 125.0:
        pre |= ~settled_after(onsets, t, FixationConfig().long_span_s)
    assert np.mean(lab[~pre] != online[~pre]) < 0.03
    assert np.mean(lab[late & ~pre] == FIXATION) > 0.97


def test_dropped_samples_and_fractional_irregular_times():
    # rows missing from the stream (a gap of a few sample periods, no NaN row) and jittered
    # fractional timestamps do not break a fixation; duration follows the real clock
    rng = np.random.default_rng(4)
    t = 1234.5678 + np.arange(300) / 120.0 + rng.normal(0, 0.0005, 300)
    t = np.sort(t)
    keep = np.ones(300, dtype=bool)
    keep[[50, 51, 52, 120, 200, 201]] = False  # dropped rows
    t = t[keep]
    x = 700 + rng.normal(0, 0.5, t.size)
    y = 300 + rng.normal(0, 0.5, t.size)
    est = push_all(t, x, y, np.ones(t.size, dtype=bool), geometry=GEO)
    assert np.mean([e.label == "fixation" for e in est]) > 0.97  # rare noise events only
    after_gap = np.flatnonzero(np.diff(t) > 1.5 / 120.0) + 1
    assert after_gap.size >= 3
    for k in after_gap:  # the samples right after each drop extend the window
        assert est[k].label == "fixation"
        assert est[k].duration_s - est[k - 1].duration_s == pytest.approx(t[k] - t[k - 1])


def test_all_lost_recording():
    lab = label_recording(np.arange(5.0), np.full(5, np.nan), np.zeros(5))
    assert np.all(lab == LOST)


# ---- decision delay -------------------------------------------------------------------


def _fixation_then(f, last_xy, dt=0.002):
    """Push a fixation of 100 samples ``dt`` apart at (100, 100) (default 500 Hz, 0.3 px
    noise), one more sample at ``last_xy``, then a saccade sample at (400, 100); return
    the last two estimates."""
    rng = np.random.default_rng(5)
    for i in range(100):
        f.push(i * dt, 100 + rng.normal(0, 0.3), 100 + rng.normal(0, 0.3), True)
    small = f.push(100 * dt, *last_xy, True)
    jump = f.push(101 * dt, 400.0, 100.0, True)
    return small, jump


def test_decision_delay_revises_the_saccade_onset():
    # the eye starts moving towards x = 400: online still a fixation, finally a saccade
    small, jump = _fixation_then(FixationFilter(), (100.8, 100.0))
    assert small.label == "fixation" and jump.label == "saccade"
    assert jump.prev_label == "saccade" and jump.prev_t_s == 0.200
    # the same sample lying behind the centroid (away from the saccade) stays a fixation
    small, jump = _fixation_then(FixationFilter(), (99.0, 100.0))
    assert small.label == "fixation" and jump.prev_label == "fixation"
    # decision delay off: the final label is the online label
    small, jump = _fixation_then(
        FixationFilter(FixationConfig(decision_delay_samples=0)), (100.8, 100.0)
    )
    assert jump.prev_label == "fixation"
    # a lost sample carries no decision; the previous valid sample's comes with the next
    f = FixationFilter()
    f.push(0.0, 1.0, 1.0, True)
    assert f.push(0.002, 1.0, 1.0, True).prev_label == "saccade"  # the segment's start
    assert f.push(0.004, math.nan, 1.0, True).prev_label is None
    assert f.push(0.006, 1.0, 1.0, True).prev_t_s == 0.002


def test_onset_needs_a_lead_only_when_the_floor_set_the_threshold():
    # a sample right at the centroid before a saccade, 10 ms apart (100 Hz: both speed
    # spans are the last interval alone): with this quiet tracker the floor (750 px/s)
    # sets the saccade threshold, so the eye is caught as it starts and the sample, not
    # ahead of the fixation, stays a fixation (onset_k_at_floor: 0.5 x scatter)
    _, jump = _fixation_then(FixationFilter(), (100.0, 100.0), dt=0.01)
    assert jump.prev_label == "fixation"
    # where the noise sets it (floor lowered below 3.5 x the speed noise), detection comes
    # late: the sample before is an onset unless clearly behind (onset_k = -0.5)
    noise_set = FixationConfig(saccade_speed_floor_px_s=1.0)
    _, jump = _fixation_then(FixationFilter(noise_set), (100.0, 100.0), dt=0.01)
    assert jump.prev_label == "saccade"
    _, jump = _fixation_then(FixationFilter(noise_set), (99.0, 100.0), dt=0.01)
    assert jump.prev_label == "fixation"


def test_onset_caught_over_several_intervals_needs_no_lead():
    # at 500 Hz the saccade sample's shorter (5 ms) span reaches back past the sample
    # before it: the eye had moved for more than one interval when it was caught, so
    # that sample is judged as where the noise sets the threshold (onset_k = -0.5)
    _, jump = _fixation_then(FixationFilter(), (100.0, 100.0))
    assert jump.prev_label == "saccade"
    _, jump = _fixation_then(FixationFilter(), (99.0, 100.0))
    assert jump.prev_label == "fixation"
    # with both spans shorter than the interval the lead is needed again (the floor raised
    # above 3.5 x this one-interval speed noise, so that it still sets the threshold)
    short = FixationConfig(speed_span_s=0.0015, onset_span_s=0.001,
                           saccade_speed_floor_px_s=2000.0)  # fmt: skip
    _, jump = _fixation_then(FixationFilter(short), (100.0, 100.0))
    assert jump.prev_label == "fixation"


def test_decision_delay_off_gives_online_labels_in_batch():
    rng = np.random.default_rng(11)
    t, x, y, v, _ = fixation_recording(rng, n=2000, rate_hz=60.0, noise_px=8.0, dwell=15)
    cfg = FixationConfig(decision_delay_samples=0)
    res = filter_recording(t, x, y, v, config=cfg)
    np.testing.assert_array_equal(res.labels, res.labels_online)


def _landing_then(f, next_x):
    """Push a 0.5 s fixation at (100, 100) (60 Hz, 0.3 px noise), a saccade sample at
    (400, 100), a still-looking landing sample at (400.5, 100), then one at ``next_x``;
    return the last two estimates."""
    rng = np.random.default_rng(3)
    dt = 1 / 60
    for i in range(30):
        f.push(i * dt, 100 + rng.normal(0, 0.3), 100 + rng.normal(0, 0.3), True)
    assert f.push(30 * dt, 400.0, 100.0, True).label == "saccade"
    landing = f.push(31 * dt, 400.5, 100.0, True)
    return landing, f.push(32 * dt, next_x, 100.0, True)


def test_settling_is_confirmed_by_the_next_sample():
    # the landing sample is as still as a fixation (online: fixation, 17 ms < settle_time_s)
    landing, nxt = _landing_then(FixationFilter(), 400.8)
    assert landing.label == "fixation" and nxt.label == "fixation"
    assert nxt.prev_label == "fixation"  # the next one is still too: confirmed
    # the next sample moves on (10 px in 17 ms: above the settle bound, below a saccade)
    # the landing was in the wobble: finally a saccade; the next one is 33 ms after the
    # saccade, past settle_time_s, so a fixation
    landing, nxt = _landing_then(FixationFilter(), 410.0)
    assert landing.label == "fixation" and nxt.prev_label == "saccade"
    assert nxt.label == "fixation"
    with_long_settle = FixationFilter(FixationConfig(settle_time_s=0.1))
    landing, nxt = _landing_then(with_long_settle, 410.0)
    assert nxt.prev_label == "saccade" and nxt.label == "saccade"  # not settled
    # without the decision delay the calm sample settles the window at once
    landing, nxt = _landing_then(
        FixationFilter(FixationConfig(decision_delay_samples=0, settle_time_s=0.1)), 410.0
    )
    assert nxt.prev_label == "fixation" and nxt.label == "fixation"


def _landing_at_speed(config, speed_px_s):
    """60 Hz, no geometry: a fixation (x alternating by 1 px: a speed noise of 60 px/s),
    a saccade sample, a landing sample moving at ``speed_px_s`` from it, then a still
    sample; the landing's and the last estimate."""
    f = FixationFilter(config)
    dt = 1 / 60
    for i in range(30):
        f.push(i * dt, 100.0 + (i % 2), 100.0, True)
    assert f.push(30 * dt, 400.0, 100.0, True).label == "saccade"
    landing = f.push(31 * dt, 400.0 + speed_px_s * dt, 100.0, True)
    return landing, f.push(32 * dt, 400.0 + speed_px_s * dt, 100.0, True)


def test_settling_needs_the_speed_below_a_fraction_of_the_saccade_threshold():
    # a quiet tracker: the floor (750 px/s) sets the saccade threshold; settle_speed_k is
    # set high so that settle_threshold_ratio alone bounds the settling speed
    loose = {"settle_speed_k": 1e3}
    # 700 px/s: slower than a saccade but above 0.8 x 750 px/s: still the wobble
    landing, nxt = _landing_at_speed(FixationConfig(**loose), 700.0)
    assert landing.label == "saccade" and nxt.prev_label == "saccade"
    # with the bound at the threshold itself (ratio 1) the same sample is at rest
    landing, nxt = _landing_at_speed(FixationConfig(settle_threshold_ratio=1.0, **loose), 700.0)
    assert landing.label == "fixation" and nxt.prev_label == "fixation"
    # below 0.8 x the threshold it settles with the default ratio too
    landing, nxt = _landing_at_speed(FixationConfig(**loose), 500.0)
    assert landing.label == "fixation" and nxt.prev_label == "fixation"


def _fixation_with_a_lone_fast_sample(config, rate_hz):
    """A still fixation at (100, 100) with one sample 30 px off at 0.3 s; every estimate."""
    f = FixationFilter(config)
    n = int(0.6 * rate_hz)
    spike = int(0.3 * rate_hz)
    xs = [130.0 if i == spike else 100.0 for i in range(n)]
    return [f.push(i / rate_hz, xs[i], 100.0, True) for i in range(n)], spike


def test_a_lone_fast_sample_at_a_high_rate_is_not_an_event():
    # 30 px in 8 ms (or 17 ms) is above the 750 px/s floor: online a saccade, but at
    # 1000 Hz the next sample, 1 ms later, is slow again, so it was no event: the window
    # goes on, and the sample's final label is the window's (a fixation)
    est, spike = _fixation_with_a_lone_fast_sample(FixationConfig(), 1000.0)
    assert est[spike].label == "saccade" and est[spike + 1].prev_label == "fixation"
    assert est[spike + 1].duration_s > 0.29  # the window did not restart
    final = final_labels_of(est)
    assert final.count("saccade") == 1  # the segment's first sample only
    # without the confirmation the lone sample is an event and restarts the window
    est, spike = _fixation_with_a_lone_fast_sample(
        FixationConfig(event_confirm_within_s=0.0), 1000.0
    )
    assert est[spike + 1].prev_label == "saccade" and est[spike + 1].duration_s < 0.01
    # at 60 Hz the next sample comes 17 ms later (> event_confirm_within_s): an event at once
    est, spike = _fixation_with_a_lone_fast_sample(FixationConfig(), 60.0)
    assert est[spike].duration_s == 0.0 and est[spike + 1].prev_label == "saccade"


def test_a_saccade_at_a_high_rate_is_confirmed_by_its_next_sample():
    # 1000 Hz: a fixation, then a 20 ms ramp of 300 px (15 px a sample), then a fixation
    f = FixationFilter()
    xs = [100.0] * 300 + [100.0 + 15.0 * (k + 1) for k in range(20)] + [400.0] * 200
    est = [f.push(i / 1000.0, x, 100.0, True) for i, x in enumerate(xs)]
    final = final_labels_of(est)
    first_fast = next(i for i in range(300, 320) if est[i].label == "saccade")
    assert first_fast <= 301 and final[first_fast] == "saccade"
    assert all(lab == "saccade" for lab in final[first_fast:320])
    assert final[-1] == "fixation" and est[-1].duration_s > 0.1


def _onset_index(config):
    """1000 Hz: a still fixation (0.05 px noise), then the eye accelerating at
    200,000 px/s^2 from 0.5 s on; the first sample labelled saccade online from then."""
    rng = np.random.default_rng(4)
    t = np.arange(700) / 1000.0
    x = 100 + rng.normal(0, 0.05, t.size) + 0.5 * 2e5 * np.clip(t - 0.5, 0, None) ** 2
    est = push_all(t, x, np.full(t.size, 100.0), np.ones(t.size, bool), config=config)
    return next(i for i in range(500, 700) if est[i].label == "saccade")


def test_the_onset_span_catches_a_saccade_sooner():
    # the 8 ms span's speed lags the eye's; over 5 ms it crosses the 750 px/s floor sooner
    with_span = _onset_index(FixationConfig())
    without = _onset_index(FixationConfig(onset_span_s=0.0))
    assert with_span < without


@pytest.mark.parametrize("rate_hz", [60.0, 120.0])
def test_the_onset_span_changes_nothing_where_samples_are_that_far_apart(rate_hz):
    rng = np.random.default_rng(12)
    t, x, y, v, _ = fixation_recording(rng, n=3000, rate_hz=rate_hz, noise_px=2.0, dwell=20)
    on = label_recording(t, x, y, v)
    off = label_recording(t, x, y, v, config=FixationConfig(onset_span_s=0.0))
    np.testing.assert_array_equal(on, off)
    assert np.any(on == SACCADE) and np.any(on == FIXATION)


def test_settling_needs_the_onset_span_calm_too():
    # after a saccade the eye wobbles with an 8 ms period: the 8 ms span sees it still
    # (its ends are one period apart), the 5 ms span does not (settle_time_s set long)
    rng = np.random.default_rng(6)
    t = np.arange(900) / 1000.0
    x = 100 + rng.normal(0, 0.05, t.size)
    x[500:] += 300.0
    wobble = slice(501, 601)
    x[wobble] += np.sin(2 * np.pi * (t[wobble] - 0.5003) / 0.008)
    y = np.full(t.size, 100.0)
    lab = label_recording(t, x, y, config=FixationConfig(settle_time_s=1.0))
    assert np.all(lab[510:600] == SACCADE)
    assert np.all(lab[620:] == FIXATION)  # settled once the wobble is over
    lab = label_recording(t, x, y, config=FixationConfig(settle_time_s=1.0, onset_span_s=0.0))
    assert np.mean(lab[510:600] == FIXATION) > 0.8


def _ahead_then_jump(config, prev_x):
    """60 Hz, 0.3 px noise: a 0.5 s fixation at x = 100, a sample at ``prev_x``, one at
    102 (ahead of the centroid by several scatter widths), then a saccade sample at 400;
    the final label of the sample at 102."""
    rng = np.random.default_rng(8)
    f = FixationFilter(config)
    dt = 1 / 60
    for i in range(30):
        f.push(i * dt, 100 + rng.normal(0, 0.3), 100 + rng.normal(0, 0.3), True)
    f.push(30 * dt, prev_x, 100.0, True)
    assert f.push(31 * dt, 102.0, 100.0, True).label == "fixation"
    return f.push(32 * dt, 400.0, 100.0, True).prev_label


def test_at_the_floor_an_onset_must_have_moved_from_its_predecessor():
    # the sample ahead of the centroid got there in the interval before it (2 px in 17 ms:
    # 120 px/s, above 2 x the speed noise): it is the saccade's onset
    assert _ahead_then_jump(FixationConfig(), 100.0) == "saccade"
    # it was already there a sample earlier (no movement): it stays a fixation
    assert _ahead_then_jump(FixationConfig(), 102.0) == "fixation"
    assert _ahead_then_jump(FixationConfig(onset_move_k=0.0), 102.0) == "saccade"


# ---- online == batch ------------------------------------------------------------------


def test_push_and_batch_agree_on_refuted_and_confirmed_events_at_1000_hz():
    rng = np.random.default_rng(21)
    t, x, y, v, _ = fixation_recording(rng, n=8000, rate_hz=1000.0, noise_px=1.0, dwell=400)
    spikes = rng.random(t.size) < 0.01  # lone glitches, 15-40 px off
    x[spikes] += rng.uniform(15, 40, spikes.sum())
    v[rng.random(t.size) < 0.01] = False
    est = push_all(t, x, y, v)
    res = filter_recording(t, x, y, v)
    final = np.array([LABEL_NAMES.index(lab) for lab in final_labels_of(est)], dtype=np.uint8)
    np.testing.assert_array_equal(final, res.labels)
    online = np.array([LABEL_NAMES.index(e.label) for e in est], dtype=np.uint8)
    np.testing.assert_array_equal(online, res.labels_online)
    np.testing.assert_array_equal(np.array([e.x_px for e in est]), res.x_px)
    np.testing.assert_array_equal(np.array([e.duration_s for e in est]), res.duration_s)
    # tentative events (online saccade inside a window) both refuted and confirmed occur
    tentative = (online == SACCADE) & (res.duration_s > 0)
    assert np.sum(tentative & (final == FIXATION)) > 20
    assert np.sum(tentative & (final == SACCADE)) > 10


@pytest.mark.parametrize("geometry", [None, GEO])
def test_push_and_batch_agree_exactly(geometry):
    rng = np.random.default_rng(7)
    n = 6000
    t = np.cumsum(rng.uniform(0.0005, 0.04, n))  # irregular, fractional
    t[100:110] = t[100]  # duplicated timestamps
    centres = rng.uniform(0, 1920, size=(n // 40 + 1, 2))
    pos = np.repeat(centres, rng.integers(5, 80), axis=0)[:n]
    if pos.shape[0] < n:
        pos = np.vstack([pos, np.repeat(pos[-1:], n - pos.shape[0], axis=0)])
    noise = np.repeat(rng.uniform(0.5, 30.0, n // 500 + 1), 500)[:n]  # changing noise level
    x = pos[:, 0] + rng.normal(0, 1, n) * noise
    y = pos[:, 1] + rng.normal(0, 1, n) * noise
    v = rng.random(n) > 0.05
    x[rng.random(n) < 0.02] = np.nan
    y[rng.random(n) < 0.02] = np.inf
    est = push_all(t, x, y, v, geometry=geometry)
    res = filter_recording(t, x, y, v, geometry=geometry)
    codes = np.array([LABEL_NAMES.index(e.label) for e in est], dtype=np.uint8)
    np.testing.assert_array_equal(codes, res.labels_online)
    final = np.array([LABEL_NAMES.index(lab) for lab in final_labels_of(est)], dtype=np.uint8)
    np.testing.assert_array_equal(final, res.labels)
    assert np.sum(final != codes) > 10  # the decision delay revises some onsets here
    np.testing.assert_array_equal(np.array([e.x_px for e in est]), res.x_px)
    np.testing.assert_array_equal(np.array([e.y_px for e in est]), res.y_px)
    np.testing.assert_array_equal(np.array([e.duration_s for e in est]), res.duration_s)
    assert len(set(codes.tolist())) == 3  # the case exercises every label


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 0.2),
            st.one_of(st.floats(-50, 2000), st.just(math.nan)),
            st.floats(-50, 1200),
            st.booleans(),
        ),
        min_size=1,
        max_size=200,
    ),
    st.sampled_from([0.001, 0.008, 0.05]),
    st.integers(1, 20),
    st.sampled_from([0.0, 0.002, 0.03]),
    st.sampled_from([-0.5, 0.0, 1.0]),
    st.sampled_from([-0.5, 1.0]),
    st.sampled_from([20.0, 750.0]),
    st.sampled_from([0.5, 0.8, 2.0]),
    st.sampled_from([0.0, 0.004, 0.1]),
    st.sampled_from([0.0, 0.003, 0.02]),
    st.sampled_from([0.0, 2.0]),
    st.sampled_from([-0.5, 0.0, 0.5]),
    st.sampled_from([0.0, 0.028, 0.1]),
)
def test_push_and_batch_agree_on_arbitrary_input(
    samples, span, window, calm, onset_k, onset_k_at_floor, floor, ratio, confirm, onset_span,
    move_k, late_k, long_span,
):  # fmt: skip
    dt, x, y, v = (np.array(c) for c in zip(*samples, strict=True))
    t = np.cumsum(dt)
    cfg = FixationConfig(speed_span_s=span, noise_window=window, noise_update_every=3,
                         settle_calm_s=calm, onset_k=onset_k, onset_k_at_floor=onset_k_at_floor,
                         saccade_speed_floor_px_s=floor, settle_threshold_ratio=ratio,
                         event_confirm_within_s=confirm, onset_span_s=onset_span,
                         onset_move_k=move_k, onset_k_caught_late=late_k,
                         long_span_s=long_span)  # fmt: skip
    est = push_all(t, x, y, v.astype(bool), config=cfg)
    codes = np.array([LABEL_NAMES.index(lab) for lab in final_labels_of(est)], dtype=np.uint8)
    np.testing.assert_array_equal(codes, label_recording(t, x, y, v, config=cfg))
    res = filter_recording(t, x, y, v, config=cfg)
    online = np.array([LABEL_NAMES.index(e.label) for e in est], dtype=np.uint8)
    np.testing.assert_array_equal(online, res.labels_online)
    np.testing.assert_array_equal(np.array([e.x_px for e in est]), res.x_px)
