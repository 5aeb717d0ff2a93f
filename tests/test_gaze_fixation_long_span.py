"""The fixation filter's long span (rule 6 of :mod:`app.gaze.fixation`): a saccade too
small to show over one sample interval in a noisy tracker's noise, found over >= 28 ms."""

from __future__ import annotations

import numpy as np
import pytest

from app.gaze.fixation import (
    FIXATION,
    LABEL_NAMES,
    FixationConfig,
    FixationFilter,
    final_labels_of,
    label_recording,
)

OFF = FixationConfig(long_span_s=0.0)


def small_saccades(rng, rate_hz, *, noise_px, n_fix=60, dwell_s=0.3, step_px=80.0):
    """Fixations joined by 80 px saccades lasting ~25 ms (at least one sample between
    the fixations), with Gaussian noise (px, per axis); returns the saccade starts too."""
    ramp = max(1, int(rate_hz * 0.025))
    pos, starts = [], []
    p = np.array([900.0, 500.0])
    for _ in range(n_fix):
        pos += [p.copy()] * int(dwell_s * rate_hz)
        d = rng.normal(size=2)
        d *= step_px / np.linalg.norm(d)
        if np.any(np.abs(p + d - (960.0, 540.0)) > 700.0):
            d = -d
        starts.append(len(pos))
        pos += [p + d * i / (ramp + 1) for i in range(1, ramp + 1)]
        p = p + d
    pos = np.array(pos)
    n = pos.shape[0]
    x = pos[:, 0] + rng.normal(0, noise_px, n)
    y = pos[:, 1] + rng.normal(0, noise_px, n)
    return np.arange(n) / rate_hz, x, y, np.array(starts)


def found(labels, starts):
    """Fraction of the saccades with a non-fixation label from 1 sample before them on."""
    return float(np.mean([np.any(labels[a - 1 : a + 4] != FIXATION) for a in starts]))


@pytest.mark.parametrize("rate_hz", [60.0, 120.0])
def test_the_long_span_finds_saccades_hidden_in_the_noise(rate_hz):
    # 10 px noise per axis: 3.5 x the one-interval speed noise (~7000 px/s at 120 Hz) is far
    # above the 750 px/s floor, and an 80 px saccade over ~25 ms stays below it
    t, x, y, starts = small_saccades(np.random.default_rng(3), rate_hz, noise_px=10.0)
    with_span = label_recording(t, x, y)
    without = label_recording(t, x, y, config=OFF)
    assert found(without, starts) < 0.2
    assert found(with_span, starts) > 0.75
    # what it marks away from the saccades stays rare (the noise's own long-span tail)
    near = np.zeros(t.size, dtype=bool)
    for a in starts:
        near[a - 1 : a + int(rate_hz * 0.025) + 3] = True
    assert np.mean(with_span[~near] != FIXATION) < 0.02


def test_the_long_span_changes_nothing_on_a_quiet_tracker_or_above_125_hz():
    # quiet: the floor, not the noise, sets the threshold; the one-interval speed catches
    # these saccades anyway
    t, x, y, _ = small_saccades(np.random.default_rng(4), 120.0, noise_px=0.3)
    np.testing.assert_array_equal(label_recording(t, x, y), label_recording(t, x, y, config=OFF))
    # at 500 Hz the 8 ms speed span already averages several intervals: no long span
    t, x, y, _ = small_saccades(np.random.default_rng(5), 500.0, noise_px=10.0)
    np.testing.assert_array_equal(label_recording(t, x, y), label_recording(t, x, y, config=OFF))


def test_the_long_span_revises_only_the_previous_sample_and_push_agrees():
    t, x, y, _ = small_saccades(np.random.default_rng(6), 120.0, noise_px=10.0, n_fix=30)
    f = FixationFilter()
    est = [f.push(a, b, c) for a, b, c in zip(t.tolist(), x.tolist(), y.tolist(), strict=True)]
    final = np.array([LABEL_NAMES.index(lab) for lab in final_labels_of(est)], dtype=np.uint8)
    np.testing.assert_array_equal(final, label_recording(t, x, y))
    # the online labels (at arrival) do not change: the long span only revises the
    # previous sample's final label, one sample later
    g = FixationFilter(OFF)
    off = [g.push(a, b, c) for a, b, c in zip(t.tolist(), x.tolist(), y.tolist(), strict=True)]
    assert [e.label for e in est] == [e.label for e in off]
    assert sum(e.prev_label != o.prev_label for e, o in zip(est, off, strict=True)) > 10


def test_long_span_validation():
    with pytest.raises(ValueError, match="long_span_s"):
        FixationConfig(long_span_s=-0.01)
    # no longer than the main span, or without the decision delay: off
    t, x, y, _ = small_saccades(np.random.default_rng(7), 120.0, noise_px=10.0, n_fix=20)
    short = FixationConfig(long_span_s=0.008)
    np.testing.assert_array_equal(label_recording(t, x, y, config=short),
                                  label_recording(t, x, y, config=OFF))  # fmt: skip
