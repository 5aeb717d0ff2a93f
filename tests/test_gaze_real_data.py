"""The fixation filter on hand-labelled real data (lookAtPoint_EL, EyeLink 1000 at 1000 Hz).

The data set is not in the repository: set ``GAZEGUIDE_LOOKATPOINT_DIR`` to its folder, or
keep it at ``shared/data/gaze/lookatpoint_el`` beside (or above) the checkout; without it
these tests are skipped. The bench (``bench/gaze_detectors.py --data DIR``) gives the full
comparison; these guard the shipped defaults on one report recording of fold A (not used
for tuning) and the bench's class mapping and resampling.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from app.gaze.fixation import FIXATION, FixationConfig, FixationFilter, final_labels_of

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench" / "gaze_lib"))

import gaze_real  # noqa: E402


def _data_dir() -> Path | None:
    env = os.environ.get("GAZEGUIDE_LOOKATPOINT_DIR")
    candidates = [Path(env)] if env else []
    candidates += [p / "shared/data/gaze/lookatpoint_el" for p in ROOT.parents]
    for c in candidates:
        if (c / "lookAtPoint_EL_S4.csv.gz").is_file():
            return c
    return None


DATA = _data_dir()
pytestmark = pytest.mark.skipif(
    DATA is None,
    reason="lookAtPoint_EL data set absent (set GAZEGUIDE_LOOKATPOINT_DIR; never committed)",
)


@pytest.fixture(scope="module")
def s4():
    return gaze_real.load(DATA, "lookAtPoint_EL_S4")


def labels_of(tr, config=None):
    from app.gaze.fixation import label_recording

    lab = label_recording(tr.t_s, tr.x_px, tr.y_px, tr.valid, config=config, geometry=tr.geometry)
    return lab == FIXATION


def test_loading_and_class_mapping(s4):
    assert s4.t_s.size > 50_000 and s4.rate_hz == 1000.0
    assert set(np.unique(s4.human)) <= {"fixation", "saccade", "pso", "blink", "undefined"}
    # PSO, saccades, blinks count as not-fixation: the human's own labels score kappa 1,
    # calling PSO samples fixation scores less, and leaving PSO out forgives exactly that
    human_fix = s4.human == "fixation"
    assert gaze_real.kappa(s4, human_fix) == 1.0
    pso_as_fix = human_fix | (s4.human == "pso")
    assert gaze_real.kappa(s4, pso_as_fix) < 0.95
    assert gaze_real.kappa(s4, pso_as_fix, drop_pso=True) == 1.0


def test_rates_keep_samples_with_their_labels(s4):
    tr = gaze_real.at_rate(s4, 500)  # every 2nd sample
    np.testing.assert_array_equal(tr.t_s, s4.t_s[::2])
    np.testing.assert_array_equal(tr.human, s4.human[::2])
    for rate in (300, 120, 60):  # the sample nearest each 1/rate grid point
        tr = gaze_real.at_rate(s4, rate)
        assert np.median(np.diff(tr.t_s)) == pytest.approx(1 / rate, abs=0.0011)
        assert tr.t_s.size == pytest.approx(s4.t_s.size * rate / 1000, rel=0.01)
        keep = np.searchsorted(s4.t_s, tr.t_s)
        np.testing.assert_array_equal(s4.t_s[keep], tr.t_s)  # original samples only
        np.testing.assert_array_equal(s4.human[keep], tr.human)
    clean = gaze_real.at_rate(s4, 60)
    noisy = gaze_real.with_remote_noise(clean, seed=1)
    d = np.hypot(*(np.array(noisy.geometry.px_to_deg(noisy.x_px, noisy.y_px))
                   - np.array(clean.geometry.px_to_deg(clean.x_px, clean.y_px))))  # fmt: skip
    assert 0.3 < np.nanmedian(d) < 0.5  # ~0.3 deg per axis
    np.testing.assert_array_equal(noisy.human, clean.human)


@pytest.mark.parametrize(("rate", "floor"), [(1000, 0.8), (500, 0.8), (300, 0.8), (120, 0.8),
                                             (60, 0.75)])  # fmt: skip
def test_default_filter_agrees_with_the_expert(s4, rate, floor):
    # a regression guard on a recording that tuned nothing (fold A's report set); the
    # bench reports every recording, pooled, with the peers beside it
    tr = gaze_real.at_rate(s4, rate)
    assert gaze_real.kappa(tr, labels_of(tr)) > floor


def test_event_figures_against_the_expert(s4):
    tr = gaze_real.at_rate(s4, 500)
    fix = labels_of(tr)
    ev = gaze_real.event_figures(tr, fix)
    assert ev["fixations_human"] > 100
    # the filter splits many of the expert's fixations (an event in the post-saccadic
    # wobble or a fast noise or microsaccade step leaves short fixation pieces): 1.5x the
    # expert's count pooled over S4-S6 at 500 Hz, a known weakness the bench reports; this
    # guards against worse
    assert 0.8 < ev["fixations_detected"] / ev["fixations_human"] < 2.0
    assert abs(ev["onset_error_median_ms"]) <= 10 and abs(ev["offset_error_median_ms"]) <= 10
    same = gaze_real.event_figures(tr, tr.human == "fixation")
    assert same["onset_abs_error_median_ms"] == 0 and same["human_fixations_missed"] == 0


def test_push_path_gives_the_bench_labels(s4):
    # the bench scores the batch twin; the product runs push(): the same labels
    tr = gaze_real.at_rate(s4, 120)
    f = FixationFilter(FixationConfig(), geometry=tr.geometry)
    pushed = [
        f.push(a, b, c, d)
        for a, b, c, d in zip(
            tr.t_s.tolist(), tr.x_px.tolist(), tr.y_px.tolist(), tr.valid.tolist(), strict=True
        )  # fmt: skip
    ]
    np.testing.assert_array_equal(np.array(final_labels_of(pushed)) == "fixation", labels_of(tr))


def test_bench_reports_the_held_out_recordings_and_never_s3(capsys):
    # the bench's --json on one condition, ours only: the pooled kappa is that of the
    # report recordings' samples put together, S3 is nowhere, the event figures are there
    sys.path.insert(0, str(ROOT / "bench"))
    import json

    import gaze_detectors
    from sklearn.metrics import cohen_kappa_score

    argv = ["--json", "--data", str(DATA), "--skip-synthetic", "--skip-throughput",
            "--detectors", "ours", "--conditions", "60Hz"]  # fmt: skip
    assert gaze_detectors.main(argv) == 0
    real = json.loads(capsys.readouterr().out)["real"]
    assert gaze_real.LEFT_OUT not in real["scored_recordings"]
    assert real["report_recordings"] == ["lookAtPoint_EL_S4", "lookAtPoint_EL_S5",
                                         "lookAtPoint_EL_S6"]  # fmt: skip
    row = real["conditions"]["60Hz"]["detectors"]["ours"]
    assert gaze_real.LEFT_OUT not in row["kappa_per_recording"]
    traces = [gaze_real.at_rate(gaze_real.load(DATA, n), 60) for n in real["report_recordings"]]
    human = np.concatenate([tr.human == "fixation" for tr in traces])
    ours = np.concatenate([labels_of(tr) for tr in traces])
    assert row["kappa_pooled"] == pytest.approx(cohen_kappa_score(human, ours), abs=1e-4)
    assert row["kappa_no_pso_pooled"] != row["kappa_pooled"]
    ev = row["events"]
    assert ev["fixations_human"] > 300 and ev["fixations_detected"] > 0
    assert {"onset_error_median_ms", "offset_error_median_ms"} <= set(ev)
