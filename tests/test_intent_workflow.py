"""The intent workflow (app.intent): recordings, the paper's labels, windows as the
runtime builds them, training with grouped CV, model files, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from sklearn.naive_bayes import GaussianNB

from app.cli import main as gazeguide
from app.controller.intent import IntentModel, IntentModelError, IntentTracker, gaze_features
from app.controller.intent_model import ScreenGeometryRecord
from app.intent.dataset import intent_labels, labelling_warnings, recording_windows
from app.intent.recording import (
    RecordingError,
    RecordingSidecar,
    read_recording,
    write_recording,
)

SCREEN = ScreenGeometryRecord(
    width_px=1920, height_px=1080, width_cm=53.1, height_cm=29.9, distance_cm=60.0
)


def _sidecar(rate_hz: float, participant: str = "P01", **kw) -> RecordingSidecar:
    return RecordingSidecar(
        tracker="test", rate_hz=rate_hz, screen=SCREEN, participant=participant,
        date="2026-12-16T00:00:00Z", **kw,
    )  # fmt: skip


def _write(tmp_path, name, t, x, y, valid, press, *, rate_hz, sidecar=True, participant="P01"):
    path = tmp_path / f"{name}.csv"
    write_recording(
        path, t_s=t, x_px=x, y_px=y, valid=valid, press=press,
        sidecar=_sidecar(rate_hz, participant),
    )  # fmt: skip
    if not sidecar:
        path.with_suffix(".json").unlink()
    return path


def _protocol(rng, *, rate_hz=30.0, presses=6, look_s=2.5, scan_s=3.0):
    """A constructed collection run: scattered gaze, then a tight fixation, press."""
    t, x, y, press = [], [], [], []
    now = 0.0
    dt = 1.0 / rate_hz
    for _ in range(presses):
        for _ in range(round(scan_s * rate_hz)):
            t.append(now)
            x.append(rng.uniform(100, 1800))
            y.append(rng.uniform(100, 1000))
            press.append(False)
            now += dt
        cx, cy = rng.uniform(300, 1600), rng.uniform(200, 900)
        m = round(look_s * rate_hz)
        for k in range(m):
            t.append(now)
            x.append(cx + rng.normal(0, 6))
            y.append(cy + rng.normal(0, 6))
            press.append(k == m - 1)
            now += dt
    n = len(t)
    return np.array(t), np.array(x), np.array(y), np.ones(n, bool), np.array(press)


# ---- labelling -----------------------------------------------------------------------------


def test_labels_are_the_valid_window_before_each_press(tmp_path):
    rate = 10.0  # n = round(2 s x 10 Hz) = 20 valid samples
    t = np.arange(60) / rate
    x = np.linspace(0, 500, 60)
    y = np.zeros(60)
    valid = np.ones(60, bool)
    valid[[40, 41, 42]] = False  # a blink inside the window: skipped, not counted
    press = np.zeros(60, bool)
    press[[25, 50]] = True
    path = _write(tmp_path, "lab", t, x, y, valid, press, rate_hz=rate)
    rec = read_recording(path)
    labels = intent_labels(rec)
    expect = np.zeros(60, bool)
    expect[6:26] = True  # rows 6..25: the 20 valid samples up to the press row 25
    expect[28:51] = True  # rows 28..50 without the 3 invalid ones = 20 valid samples
    expect[[40, 41, 42]] = False
    assert labels.tolist() == expect.tolist()
    assert int(labels[valid].sum()) == 40


def test_windows_are_the_runtime_tracker_features_with_last_sample_labels(tmp_path):
    rng = np.random.default_rng(3)
    t, x, y, valid, press = _protocol(rng, rate_hz=30.0, presses=3)
    valid[100:104] = False
    path = _write(tmp_path, "w", t, x, y, valid, press, rate_hz=30.0)
    rec = read_recording(path)
    w = recording_windows(rec, stride=4)
    labels = intent_labels(rec)
    n = 60
    vidx = np.flatnonzero(valid)
    rows = np.searchsorted(t, w.t_s)
    # each window: gaze_features of the last n valid samples ending at its row, and the
    # label of that row; stride 4 between windows (in full-window samples)
    for k, i in enumerate(rows):
        last = vidx[vidx <= i][-n:]
        assert len(last) == n and last[-1] == i
        g = gaze_features(x[last], y[last])
        assert w.X[k][2] == g[2]
        assert w.X[k][:2] == pytest.approx(g[:2], rel=1e-12, abs=1e-9)
        assert w.y[k] == int(labels[i])
    first_full = vidx[n - 1]
    assert rows[0] == first_full
    assert np.all(np.diff(np.searchsorted(vidx, rows)) == 4)
    # the same rows through the runtime tracker with a model give those features too
    model = IntentModel(rate_hz=30.0).fit(w.X, w.y)
    tr = IntentTracker(model, rate_hz=30.0)
    feats = {}
    for i in range(len(t)):
        e = tr.push(t[i], x[i], y[i], bool(valid[i]))
        if e.features is not None:
            feats[i] = e.features
    assert all(feats[i] == tuple(w.X[k]) for k, i in enumerate(rows))


# ---- bad input -----------------------------------------------------------------------------


def test_recording_problems_are_named(tmp_path):
    rng = np.random.default_rng(1)
    t, x, y, valid, press = _protocol(rng, rate_hz=30.0, presses=3)
    # no presses: an error naming it
    p = _write(tmp_path, "nopress", t, x, y, valid, np.zeros_like(press), rate_hz=30.0)
    with pytest.raises(RecordingError, match="no presses"):
        labelling_warnings(read_recording(p))
    # a press within the first 2 s, two presses 1 s apart, 1.5 s without valid gaze
    pr = press.copy()
    pr[20] = True  # t = 0.67 s
    pr[np.flatnonzero(press)[1] - 30] = True  # 1 s before the second press
    va = valid.copy()
    va[200:245] = False
    p = _write(tmp_path, "doubtful", t, x, y, va, pr, rate_hz=30.0)
    warnings = " | ".join(labelling_warnings(read_recording(p)))
    assert "first 2 s" in warnings
    assert "1.000 s apart" in warnings and "overlap" in warnings
    assert "without valid gaze" in warnings and "tracking lost" in warnings


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        (["0.0,1,1,1,", "0.2,1,1,1,", "0.1,1,1,1,"], "unsorted"),
        (["0.0,1,1,1,", "0.1,1,1,1,", "0.1,1,1,1,"], "repeats"),
        (["0.0,1,1,1,", "0.1,,1,1,"], "valid = 1 but"),
        (["0.0,1,1,2,"], "column 'valid'"),
        (["0.0,1,1,1,enter"], "column 'key'"),
        (["0.0,abc,1,1,"], "'x_px'.*not a number"),
    ],
)
def test_malformed_csv_is_refused_naming_the_line(tmp_path, rows, message):
    p = tmp_path / "bad.csv"
    p.write_text("t_s,x_px,y_px,valid,key\n" + "\n".join(rows) + "\n")
    with pytest.raises(RecordingError, match=message):
        read_recording(p)


def test_csv_without_sidecar_reads_with_a_warning(tmp_path):
    rng = np.random.default_rng(2)
    t, x, y, valid, press = _protocol(rng, rate_hz=30.0, presses=2)
    t = t + rng.normal(0, 1e-4, len(t))  # a real tracker's jittered clock
    p = _write(tmp_path, "bare", t, x, y, valid, press, rate_hz=30.0, sidecar=False)
    rec = read_recording(p)
    assert rec.sidecar is None
    assert rec.rate_hz == pytest.approx(30.0, rel=1e-3)
    assert "median sample interval" in rec.warnings[0] and "unit px" in rec.warnings[0]


def test_a_refused_write_leaves_nothing(tmp_path):
    t = np.array([0.0, 0.2, 0.1])
    with pytest.raises(RecordingError, match="unsorted"):
        write_recording(
            tmp_path / "r.csv", t_s=t, x_px=t, y_px=t, valid=np.ones(3, bool),
            press=np.zeros(3, bool), sidecar=_sidecar(30.0),
        )  # fmt: skip
    assert list(tmp_path.iterdir()) == []


# ---- train, save, load ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("recs")
    rng = np.random.default_rng(11)
    paths = []
    for k in range(4):
        t, x, y, valid, press = _protocol(rng, rate_hz=30.0, presses=5)
        paths.append(_write(d, f"r{k}", t, x, y, valid, press, rate_hz=30.0,
                            participant=f"P{k % 2}"))  # fmt: skip
    return paths


def test_train_save_load_gives_the_same_posteriors(tmp_path, recordings, capsys):
    out = tmp_path / "m" / "model.json"
    rc = gazeguide(["intent", "train", *map(str, recordings), "-o", str(out), "--json"])
    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    keys = list(report)
    for k in ("auc", "brier", "accuracy", "dwell_auc", "dwell_brier", "dwell_accuracy"):
        assert 0.0 <= report[k] <= 1.0, k
        assert keys.index(k) < keys.index("folds")
    assert report["cv_groups"] == "participant" and report["n_folds"] == 2
    assert len(report["folds"]) == 2 and len(report["reliability"]) == 10
    assert report["synthetic_data"] is False
    assert out.with_name("model.reliability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    model = IntentModel.from_json(out.read_text())
    assert model.rate_hz == 30.0 and model.unit == "px" and model.cv_auc == report["auc"]
    assert model.training.n_windows == report["n_windows"]
    # refit the same windows with scikit-learn: the loaded model's posteriors agree
    wins = [recording_windows(read_recording(p)) for p in recordings]
    X = np.concatenate([w.X for w in wins])
    y = np.concatenate([w.y for w in wins])
    gnb = GaussianNB().fit(X, y)
    ours = np.array([model.posterior(r) for r in X])
    assert np.max(np.abs(ours - gnb.predict_proba(X)[:, 1])) < 1e-12
    # the figures are not trivial on these constructed runs (fixations before presses)
    assert report["auc"] > 0.8


def test_evaluate_scores_a_saved_model_and_refuses_another_rate(tmp_path, recordings, capsys):
    out = tmp_path / "model.json"
    assert gazeguide(["intent", "train", *map(str, recordings[:3]), "-o", str(out)]) == 0
    capsys.readouterr()
    assert gazeguide(["intent", "evaluate", str(out), str(recordings[3]), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_recordings"] == 1 and rep["auc"] is not None and rep["dwell_auc"] is not None
    # the same run at 60 Hz: refused, unless resampling is asked for
    rec = read_recording(recordings[3])
    t2 = np.arange(0, rec.t_s[-1], 1 / 60.0)
    fast = _write(tmp_path, "fast", t2, np.interp(t2, rec.t_s, rec.x_px),
                  np.interp(t2, rec.t_s, rec.y_px), np.ones(len(t2), bool),
                  np.isin(np.arange(len(t2)), np.searchsorted(t2, rec.t_s[rec.press])),
                  rate_hz=60.0)  # fmt: skip
    assert gazeguide(["intent", "evaluate", str(out), str(fast)]) == 2
    assert "trained at 30 Hz" in capsys.readouterr().err
    assert gazeguide(["intent", "evaluate", str(out), str(fast), "--resample", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert any("resampled from 60 Hz to 30 Hz" in w for w in rep["warnings"])


def test_training_failure_leaves_nothing_behind(tmp_path, recordings, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,x_px,y_px,valid,key\n0.0,1,1,1,\n0.0,1,1,1,\n")
    out = tmp_path / "out"
    out.mkdir()
    rc = gazeguide(["intent", "train", str(recordings[0]), str(bad), "-o", str(out / "m.json")])
    assert rc == 2
    assert "repeats" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def test_gaze_that_never_moves_is_named_with_the_recordings_warnings(tmp_path, capsys):
    """A flat-lined tracker (the same point in every sample) is refused naming the
    features that do not vary, and the recordings' warnings come first (was: "field
    'var': model variances must be > 0", about a model file nobody had given)."""
    n = 600
    t = np.arange(n) / 60.0
    press = np.zeros(n, bool)
    press[[30, 300, 330]] = True  # at 0.5 s, and two presses 0.5 s apart
    p = _write(tmp_path, "flat", t, np.full(n, 100.0), np.full(n, 100.0), np.ones(n, bool),
               press, rate_hz=60.0)  # fmt: skip
    out = tmp_path / "out"
    out.mkdir()
    rc = gazeguide(["intent", "train", str(p), "-o", str(out / "m.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "the same in every" in err and "g1" in err and "variances" not in err, err
    assert err.index("first 2 s") < err.index("error:"), err
    assert list(out.iterdir()) == []


# ---- model files ---------------------------------------------------------------------------


def test_an_old_model_file_still_loads():
    rng = np.random.default_rng(0)
    X = np.r_[rng.normal(5, 1, (50, 3)), rng.normal(50, 10, (50, 3))]
    y = np.r_[np.ones(50, int), np.zeros(50, int)]
    m = IntentModel(rate_hz=60.0, metadata={"synthetic": True}).fit(X, y)
    data = json.loads(m.to_json())
    for new in ("window_s", "screen", "training"):
        data.pop(new)  # what the first format wrote
    old = IntentModel.from_json(json.dumps(data))
    assert old.posterior((5, 5, 5)) == m.posterior((5, 5, 5))
    assert old.synthetic is True and old.cv_auc is None and old.window_s == 2.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("theta"), "field 'theta' is missing"),
        (lambda d: d.pop("unit"), "field 'unit' is missing"),
        (lambda d: d.update(extra_key=1), "field 'extra_key' is not part of the format"),
        (lambda d: d.update(training={"n_windows": 3}), "field 'training.recordings' is missing"),
        (lambda d: d.update(screen={"width_px": -1, "height_px": 2}), "screen.width_px"),
        (lambda d: d["var"][1].__setitem__(0, math.inf), "finite"),
    ],
)
def test_model_file_problems_name_the_field(change, message):
    rng = np.random.default_rng(0)
    X = np.r_[rng.normal(5, 1, (50, 3)), rng.normal(50, 10, (50, 3))]
    y = np.r_[np.ones(50, int), np.zeros(50, int)]
    data = json.loads(IntentModel(rate_hz=60.0).fit(X, y).to_json())
    change(data)
    with pytest.raises(IntentModelError, match=message):
        IntentModel.from_json(json.dumps(data))
