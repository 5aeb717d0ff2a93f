"""The error analysis of the fixation bench (bench/gaze_lib/gaze_errors.py): each kind of
disagreement with the expert lands in its class, with its sample count and kappa cost."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from sklearn.metrics import cohen_kappa_score

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench" / "gaze_lib"))

import gaze_errors  # noqa: E402

F, S, P, B = "fixation", "saccade", "pso", "blink"


def expert_and_detector():
    """An expert's labels and a detector's fixation mask with one disagreement of each
    kind, written side by side: (expert label, detector says fixation) per sample."""
    rows = (
        [(F, True)] * 10
        + [(F, False)] * 2  # onset early: the detector leaves the fixation 2 samples soon
        + [(S, False)] * 3
        + [(S, True)] * 2  # offset early: the saccade's last samples called fixation
        + [(P, True)] * 4  # the PSO called fixation
        + [(F, False)] * 3  # ... and the next fixation's start (after the PSO) late
        + [(F, True)] * 10
        + [(F, False)] * 2  # a spurious saccade splits a fixation
        + [(F, True)] * 10
        + [(S, True)] * 3  # a saccade's first samples called fixation: onset late
        + [(S, False)] * 4
        + [(F, True)] * 10
        + [(B, True)] * 2  # the eyelid: valid gaze the expert calls blink
        + [(B, False)] * 5
        + [(F, False)] * 2  # ... and the fixation after it, near the loss
        + [(F, True)] * 10
    )
    human = np.array([r[0] for r in rows], dtype=object)
    fix = np.array([r[1] for r in rows])
    valid = np.ones(human.size, bool)
    valid[np.flatnonzero(human == B)[2:]] = False  # the closed lid: lost samples
    return human, valid, fix


def test_each_kind_of_disagreement_gets_its_class():
    human, valid, fix = expert_and_detector()
    cls = gaze_errors.classify(human, valid, fix)
    counts = {c: int((cls == c).sum()) for c in set(cls) - {""}}
    assert counts == {
        "FN saccade onset early": 2,
        "FP saccade offset early": 2,
        "FP PSO called fixation": 4,
        "FN fixation start late after PSO": 3,
        "FN split": 2,
        "FP saccade onset late": 3,
        "FP blink/loss": 2,
        "FN near blink/loss": 2,
    }
    assert np.all((cls == "") == (fix == (human == F)))  # every disagreement, and no other


def test_the_costs_are_what_agreeing_on_each_class_would_gain():
    human, valid, fix = expert_and_detector()
    trace = SimpleNamespace(human=human, valid=valid)
    half = len(human) // 2  # two recordings, pooled
    parts = [SimpleNamespace(human=human[s], valid=valid[s]) for s in (slice(0, half),
             slice(half, None))]  # fmt: skip
    pooled = gaze_errors.analysis(parts, [fix[:half], fix[half:]])
    whole = gaze_errors.analysis([trace], [fix])
    k0 = cohen_kappa_score(human == F, fix)
    assert whole["kappa_pooled"] == pytest.approx(k0, abs=1e-4)
    assert whole["disagreements"] == int((fix != (human == F)).sum())
    cls = gaze_errors.classify(human, valid, fix)
    for name, row in whole["classes"].items():
        fixed = fix.copy()
        fixed[cls == name] = human[cls == name] == F
        assert row["kappa_cost"] == pytest.approx(cohen_kappa_score(human == F, fixed) - k0,
                                                  abs=1e-4)  # fmt: skip
        assert row["kappa_cost"] > 0
    costs = [r["kappa_cost"] for r in whole["classes"].values()]
    assert costs == sorted(costs, reverse=True)
    # the split between the recordings falls inside a fixation: the pooled figures agree
    assert pooled["classes"] == whole["classes"]


def test_onset_lags_count_samples_from_the_expert_onset():
    human, valid, fix = expert_and_detector()
    # saccade 1: the detector left the fixation 2 samples early; saccade 2: 3 samples late
    assert gaze_errors.onset_lags(human, fix).tolist() == [-2, 3]
    assert gaze_errors.analysis([SimpleNamespace(human=human, valid=valid)], [fix])[
        "onset_lag_samples"
    ] == {"saccades": 2, "median": 0.5, "p10_p90": [-1.5, 2.5]}


def test_the_recording_with_approximate_labels_is_refused(tmp_path):
    with pytest.raises(ValueError, match="approximate labels"):
        gaze_errors.report(tmp_path, ("lookAtPoint_EL_S3",), ("1000Hz",), {})
