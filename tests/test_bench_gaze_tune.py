"""The choice rule of the fixation filter's tuning grid (bench/gaze_lib/gaze_tune.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench" / "gaze_lib"))

import gaze_tune  # noqa: E402

TUNE = ("S1", "S2")


def row(name, real_by_rate, sim):
    """A grid row: every rate's kappa for both tuning recordings and a report one."""
    real = {r: {"S1": k, "S2": k, "S4": 0.0} for r, k in real_by_rate.items()}
    return ({"name": name}, real, sim)


OK_SIM = {"remote-60Hz": 0.80, "lab-500Hz": 0.85}


def test_the_worst_rate_decides_among_the_settings_that_keep_the_simulated_floor():
    rows = [
        row("even", {1000: 0.88, 60: 0.86}, OK_SIM),
        row("peaky", {1000: 0.95, 60: 0.84}, OK_SIM),  # higher mean, lower worst rate
        # the best on the real data, but below the simulated floor at 500 Hz: excluded
        row("sim-loses", {1000: 0.95, 60: 0.95}, {"remote-60Hz": 0.80, "lab-500Hz": 0.839}),
    ]
    params, margin = gaze_tune.choose(rows, TUNE)
    assert params == {"name": "even"} and margin == pytest.approx(0.86 - gaze_tune.GOAL_REAL)
    # the report recording plays no part: a row can not win by it
    rows[1][1][60]["S4"] = 1.0
    assert gaze_tune.choose(rows, TUNE)[0] == {"name": "even"}


def test_a_tie_at_the_worst_rate_goes_to_the_larger_mean():
    rows = [
        row("off", {1000: 0.88, 60: 0.86}, OK_SIM),  # first in the grid's order
        row("on", {1000: 0.89, 60: 0.86 - gaze_tune.TIE / 2}, OK_SIM),  # ties at 60 Hz
        row("lower", {1000: 0.99, 60: 0.85}, OK_SIM),  # no tie: the worst rate decides
    ]
    params, margin = gaze_tune.choose(rows, TUNE)
    assert params == {"name": "on"}
    assert margin == pytest.approx(0.86 - gaze_tune.TIE / 2 - gaze_tune.GOAL_REAL)


def test_no_setting_keeping_the_floor_is_an_error():
    rows = [row("x", {60: 0.9}, {"remote-60Hz": 0.70, "lab-500Hz": 0.90})]
    with pytest.raises(ValueError, match="simulated floor"):
        gaze_tune.choose(rows, TUNE)
