"""Fixation detectors side by side: our adaptive-window filter vs the field's (simulation data).

Data (all **simulated**, :mod:`app.gaze.synthetic`; generator and noise parameters fixed
before any tuning): two tracker profiles, ``remote-60Hz`` (~0.3 deg RMS, AR-correlated
noise) and ``lab-500Hz`` (~0.03 deg RMS), each with drift, microsaccades, blinks with lid
artefacts, data-loss bursts, one-eye-invalid samples, dropped rows and timestamp jitter,
and a per-recording noise factor. Our filter's defaults were chosen with ``--tune`` on the
tuning seeds (0-9) with one parameter set for both profiles; the report uses other seeds
(100 onwards). Peers' "tuned" variants are tuned on the same tuning seeds, per profile.

Human-labelled data: none is used. No package installable here from a registry ships a
human-labelled eye-movement data set (e.g. Andersson et al. 2017, Lund; GazeCom; Hollywood2
EM) with its labels; those are downloads from their own sites (remodnav's own labelled
tests fetch Andersson et al.'s annotated files with datalad at test time; the wheel does
not contain them), and this machine has no internet beyond package registries. Checked
again in PyPI's package list (eye-movement, saccade, fixation, gaze data-set words): the one
candidate that ships recordings, ``eyestudio`` 1.0.0 (2010 thesis tool), has stimulus-
scripted test recordings without human event labels and no licence (``License: UNKNOWN``,
no licence file), so it is not used. Nothing is fabricated in their place.

Detectors (kappa is Cohen's kappa of fixation vs not, over the samples the tracker
reports as valid; lost samples are given to the peers as NaN / their missing marker):

- ``ours``: :func:`app.gaze.fixation.label_recording` with the default
  :class:`FixationConfig` and the screen geometry (thresholds in deg): the final labels
  that the online ``push()`` reports with a decision delay of one valid sample (rule 5 of
  :mod:`app.gaze.fixation`: 17 ms at 60 Hz, 2 ms at 500 Hz). ``ours/online``: the same
  filter's undelayed labels (``decision_delay_samples=0``), final when each sample arrives.
  ``onset_k`` (-0.5) was picked on the tuning seeds from -1, -0.5, -0.25, 0.
- ``pm-ivt`` / ``pm-idt`` / ``pm-ihmm``: pymovements I-VT, I-DT, I-HMM on positions in deg
  (velocities: pymovements' ``pos2vel``, method "smooth"), timesteps in ms.
  ``default``: documented defaults (I-VT 20 deg/s, I-DT 1.0 deg, 100 ms minimum duration).
  pymovements documents no settings per sampling rate, so the second variant, ``tuned``,
  picks the main threshold on the tuning seeds for each profile (an advantage to the peer).
  I-DT refuses jittered timestamps, so it runs on sample indices (durations in samples).
- ``remodnav``: ``default``: its defaults (designed for >= 250 Hz). ``rate``: filter
  lengths (savgol, median filter; documented in seconds) set to at least 3 samples at the
  data's rate and, for the noisy remote profile, ``noise_factor`` raised as its help says
  ("increase for noisy data"). PURS (pursuit) counts as fixation: the data have no pursuit.
- ``i2mc``: ``default``: its defaults (which refuse 60 Hz data: the Chebyshev filter needs
  more samples per window than 0.2 s at 60 Hz gives; its error message says to lower
  ``chebyOrder`` or turn ``downsampFilter`` off). ``rate``: downsampling levels that divide
  the rate, and ``downsampFilter`` off where the error message asks for it.

Run: ``.venv/bin/python bench/gaze_detectors.py [--json] [--seeds N] [--tune]``.
Timings depend on machine load; say under what load they were measured. ``samples_per_s``
is wall-clock; ``samples_per_cpu_s`` divides by this process's CPU time (closer to an
idle core's figure when the machine is shared; every detector here runs on one core).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.metrics import cohen_kappa_score

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.gaze.fixation import FIXATION, FixationConfig, label_recording  # noqa: E402
from app.gaze.synthetic import (  # noqa: E402
    LAB_500HZ,
    REMOTE_60HZ,
    TRUE_FIXATION,
    SyntheticRecording,
    generate_recording,
)

DURATION_S = {"remote-60Hz": 90.0, "lab-500Hz": 30.0}
TUNE_SEEDS = tuple(range(10))
REPORT_SEED0 = 100


def kappa(rec: SyntheticRecording, is_fix: np.ndarray) -> float:
    m = rec.valid
    return float(cohen_kappa_score(rec.truth[m] == TRUE_FIXATION, is_fix[m]))


# ---- detectors: each returns a boolean "fixation" mask per sample ---------------------


def run_ours(rec: SyntheticRecording, config: FixationConfig | None = None) -> np.ndarray:
    lab = label_recording(
        rec.t_s, rec.x_px, rec.y_px, rec.valid, config=config, geometry=rec.geometry
    )
    return lab == FIXATION


def _deg(rec: SyntheticRecording):
    x = np.where(rec.valid, rec.x_px, np.nan)
    y = np.where(rec.valid, rec.y_px, np.nan)
    xd, yd = rec.geometry.px_to_deg(x, y)
    return np.column_stack([xd, yd])


def _events_to_mask(t_ms: np.ndarray, onsets, offsets) -> np.ndarray:
    mask = np.zeros(t_ms.size, dtype=bool)
    for a, b in zip(onsets, offsets, strict=True):
        i0, i1 = np.searchsorted(t_ms, a, side="left"), np.searchsorted(t_ms, b, side="right")
        mask[i0:i1] = True
    return mask


def _pm_frame(events):
    df = events.frame
    return df["onset"].to_numpy(), df["offset"].to_numpy()


def run_pm(rec: SyntheticRecording, method: str, params: dict) -> np.ndarray:
    import pymovements as pm
    from pymovements.transforms.numpy import pos2vel

    pos = _deg(rec)
    t_ms = np.round((rec.t_s - rec.t_s[0]) * 1000.0).astype(np.int64)
    if method == "idt":
        # pymovements' I-DT refuses irregular timesteps ("interval between timesteps must be
        # constant"), which every real tracker's jittered clock gives; run it on sample
        # indices with the minimum duration converted to samples
        p = dict(params)
        p["minimum_duration"] = max(
            1, int(round(p["minimum_duration"] * rec.profile.rate_hz / 1000))
        )
        ev = pm.events.idt(pos, timesteps=None, **p)
        on, off = _pm_frame(ev)
        idx = np.arange(t_ms.size)
        return _events_to_mask(idx, on, off)
    else:
        vel = pos2vel(pos, sampling_rate=rec.profile.rate_hz, method="smooth")
        fn = pm.events.ivt if method == "ivt" else pm.events.ihmm
        ev = fn(vel, timesteps=t_ms, **params)
    on, off = _pm_frame(ev)
    return _events_to_mask(t_ms, on, off)


def run_remodnav(rec: SyntheticRecording, variant: str) -> np.ndarray:
    from remodnav.clf import EyegazeClassifier

    rate = rec.profile.rate_hz
    px2deg = rec.geometry.deg_per_px_center
    clf_kw, pre_kw = {}, {}
    if variant == "rate":
        three = 3.0 / rate
        pre_kw = {
            "savgol_length": max(0.019, three if int(round(three * rate)) % 2 else 4.0 / rate),
            "median_filter_length": max(0.05, three),
        }
        clf_kw = {
            "min_saccade_duration": max(0.01, 2.0 / rate),
            "min_fixation_duration": max(0.04, 3.0 / rate),
            "max_pso_duration": max(0.04, 3.0 / rate),
            "min_intersaccade_duration": max(0.04, 3.0 / rate),
        }
        if rate < 250:
            clf_kw["noise_factor"] = 8.0
    data = np.rec.fromarrays(
        [np.where(rec.valid, rec.x_px, np.nan), np.where(rec.valid, rec.y_px, np.nan)],
        names="x,y",
    )
    clf = EyegazeClassifier(px2deg=px2deg, sampling_rate=rate, **clf_kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pp = clf.preproc(data, **pre_kw)
        events = clf(pp)
    t_rel = np.arange(rec.t_s.size) / rate  # remodnav assumes regular sampling
    mask = np.zeros(rec.t_s.size, dtype=bool)
    for ev in events:
        if ev["label"] in ("FIXA", "PURS"):
            i0 = np.searchsorted(t_rel, ev["start_time"] - 1e-9, side="left")
            i1 = np.searchsorted(t_rel, ev["end_time"] - 1e-9, side="left")
            mask[i0:i1] = True
    return mask


def run_i2mc(rec: SyntheticRecording, variant: str) -> np.ndarray:
    import I2MC
    import pandas as pd

    g = rec.geometry
    rate = rec.profile.rate_hz
    miss_x, miss_y = -float(g.width_px), -float(g.height_px)
    df = pd.DataFrame(
        {
            "time": (rec.t_s - rec.t_s[0]) * 1000.0,
            "average_X": np.where(rec.valid, rec.x_px, miss_x),
            "average_Y": np.where(rec.valid, rec.y_px, miss_y),
        }
    )
    opt = {
        "xres": g.width_px,
        "yres": g.height_px,
        "freq": rate,
        "missingx": miss_x,
        "missingy": miss_y,
        "scrSz": [g.width_cm, g.height_cm],
        "disttoscreen": g.distance_cm,
    }
    if variant == "rate":
        r = int(round(rate))
        opt["downsamples"] = [d for d in (2, 3, 5, 10) if r % d == 0][:3]
        if round(0.2 * rate) < 25:  # the Chebyshev filter needs >= 25 samples per window
            opt["downsampFilter"] = False
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fix, _, _ = I2MC.I2MC(df, opt, logging=False)
    mask = np.zeros(rec.t_s.size, dtype=bool)
    if fix:
        for a, b in zip(fix["start"], fix["end"], strict=True):
            mask[int(a) : int(b) + 1] = True
    return mask


PM_DEFAULTS = {
    "ivt": {"velocity_threshold": 20.0, "minimum_duration": 100},
    "idt": {"dispersion_threshold": 1.0, "minimum_duration": 100},
    "ihmm": {"minimum_duration": 100},
}
PM_GRIDS = {
    "ivt": [
        {"velocity_threshold": v, "minimum_duration": d}
        for v in (20, 30, 50, 80, 120)
        for d in (40, 100)
    ],
    "idt": [
        {"dispersion_threshold": v, "minimum_duration": d}
        for v in (0.5, 1.0, 1.5, 2.5)
        for d in (40, 100)
    ],
    "ihmm": [{"minimum_duration": d} for d in (20, 40, 60, 100)],
}


def detectors(pm_tuned: dict[str, dict[str, dict]]):
    """name -> fn(rec) for every detector and variant."""
    out = {
        "ours": lambda r: run_ours(r),
        "ours/online": lambda r: run_ours(r, FixationConfig(decision_delay_samples=0)),
    }
    for m in ("ivt", "idt", "ihmm"):
        out[f"pm-{m}/default"] = lambda r, m=m: run_pm(r, m, PM_DEFAULTS[m])
        out[f"pm-{m}/tuned"] = lambda r, m=m: run_pm(r, m, pm_tuned[r.profile.name][m])
    for v in ("default", "rate"):
        out[f"remodnav/{v}"] = lambda r, v=v: run_remodnav(r, v)
        out[f"i2mc/{v}"] = lambda r, v=v: run_i2mc(r, v)
    return out


def recordings(profile, seeds):
    return [generate_recording(profile, duration_s=DURATION_S[profile.name], seed=s) for s in seeds]


def tune_pm(profiles) -> dict[str, dict[str, dict]]:
    """Best pymovements parameters per profile on (two of) the tuning seeds."""
    tuned: dict[str, dict[str, dict]] = {}
    for prof in profiles:
        recs = recordings(prof, TUNE_SEEDS[:2])
        tuned[prof.name] = {}
        for m, grid in PM_GRIDS.items():
            scores = []
            for params in grid:
                try:
                    scores.append(np.mean([kappa(r, run_pm(r, m, params)) for r in recs]))
                except Exception:  # a setting the detector refuses scores nothing
                    scores.append(-np.inf)
            tuned[prof.name][m] = grid[int(np.argmax(scores))]
    return tuned


def tune_ours() -> None:
    """Grid over our filter's main parameters on the tuning seeds; one set for both
    profiles, ranked by the sum of the two mean kappas. Prints the top settings. (The
    defaults were picked from this grid; scatter_baseline 8 over 2, within 0.004 kappa
    here, because it keeps heavily filtered tracker noise (AR 0.9) from chopping
    fixations: 98.5 % vs 95.9 % of samples kept as fixation.)"""
    recs = {p.name: recordings(p, TUNE_SEEDS) for p in (REMOTE_60HZ, LAB_500HZ)}
    rows = []
    grid = itertools.product(
        (2.5, 3.0, 3.5), (2.75, 3.0, 3.25, 3.5), (2, 4, 8), (1.25, 1.5, 2.0), (0.008, 0.01, 0.012)
    )
    for sk, dk, sb, stk, stt in grid:
        cfg = FixationConfig(
            step_k=sk, dispersion_k=dk, scatter_baseline=sb, settle_k=stk, settle_time_s=stt
        )
        ks = {n: float(np.mean([kappa(r, run_ours(r, cfg)) for r in rs])) for n, rs in recs.items()}
        rows.append((sum(ks.values()), ks, cfg))
    rows.sort(key=lambda r: -r[0])
    for _, ks, cfg in rows[:10]:
        print({k: round(v, 4) for k, v in ks.items()}, cfg)


def throughput() -> dict:
    """Our filter's speed: batch labelling of a 1,000,000-sample recording (best of 3) and
    the online push() per sample (median and p99 over 50,000 samples), one core."""
    from app.gaze.fixation import FixationFilter, filter_recording

    rec = generate_recording(LAB_500HZ, duration_s=2000.0, seed=999)
    n = rec.t_s.size
    best, best_cpu = np.inf, np.inf
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        filter_recording(rec.t_s, rec.x_px, rec.y_px, rec.valid, geometry=rec.geometry)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    f = FixationFilter(geometry=rec.geometry)
    m = 50_000
    ts, xs, ys, vs = (a[:m].tolist() for a in (rec.t_s, rec.x_px, rec.y_px, rec.valid))
    dts = np.empty(m)
    clock = time.perf_counter_ns
    for i in range(m):
        t0 = clock()
        f.push(ts[i], xs[i], ys[i], vs[i])
        dts[i] = clock() - t0
    return {
        "batch_samples": int(n),
        "batch_samples_per_s": round(n / best),
        "batch_samples_per_cpu_s": round(n / max(best_cpu, 1e-9)),
        "push_median_us": round(float(np.median(dts)) / 1000.0, 2),
        "push_p99_us": round(float(np.percentile(dts, 99)) / 1000.0, 2),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seeds", type=int, default=3, help="report recordings per profile")
    ap.add_argument("--seed0", type=int, default=REPORT_SEED0, help="first report seed")
    ap.add_argument(
        "--tune", action="store_true", help="grid-search our filter on the tuning seeds"
    )
    args = ap.parse_args(argv)
    logging.getLogger("remodnav").setLevel(logging.ERROR)
    # pymovements' I-DT warns on every all-NaN window (lost data); the count says nothing
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="pymovements")
    if args.tune:
        tune_ours()
        return 0
    t_start = time.perf_counter()
    profiles = (REMOTE_60HZ, LAB_500HZ)
    pm_tuned = tune_pm(profiles)
    dets = detectors(pm_tuned)
    result: dict = {
        "data": "simulation (app.gaze.synthetic); no human-labelled data available offline",
        "report_seeds": list(range(args.seed0, args.seed0 + args.seeds)),
        "tune_seeds": list(TUNE_SEEDS),
        "pm_tuned_params": pm_tuned,
        "datasets": {},
    }
    for prof in profiles:
        recs = recordings(prof, range(args.seed0, args.seed0 + args.seeds))
        n_total = int(sum(r.t_s.size for r in recs))
        per: dict = {}
        for name, fn in dets.items():
            ks, elapsed, cpu, err = [], 0.0, 0.0, None
            for r in recs:
                t0, c0 = time.perf_counter(), time.process_time()
                try:
                    mask = fn(r)
                except Exception as exc:  # a detector that refuses the data scores nothing
                    err = f"{type(exc).__name__}: {str(exc)[:160]}"
                    break
                elapsed += time.perf_counter() - t0
                cpu += time.process_time() - c0
                ks.append(kappa(r, mask))
            if err is not None:
                per[name] = {"error": err}
            else:
                per[name] = {
                    "kappa_mean": round(float(np.mean(ks)), 4),
                    "kappa_min": round(float(np.min(ks)), 4),
                    "samples_per_s": round(n_total / max(elapsed, 1e-9)),
                    "samples_per_cpu_s": round(n_total / max(cpu, 1e-9)),
                }
        result["datasets"][prof.name] = {
            "rate_hz": prof.rate_hz,
            "recordings": len(recs),
            "samples": n_total,
            "detectors": per,
        }
    result["ours_throughput"] = throughput()
    result["wall_s"] = round(time.perf_counter() - t_start, 1)
    if args.json:
        print(json.dumps(result))
    else:
        for ds, d in result["datasets"].items():
            print(f"{ds} (simulation, {d['recordings']} recordings, {d['samples']} samples)")
            for name, r in sorted(
                d["detectors"].items(), key=lambda kv: -kv[1].get("kappa_mean", -9)
            ):
                if "error" in r:
                    print(f"  {name:22s} error: {r['error']}")
                else:
                    print(f"  {name:22s} kappa {r['kappa_mean']:.3f} (min {r['kappa_min']:.3f})"
                          f"  {r['samples_per_s']:>12,} samples/s")  # fmt: skip
        print(f"ours, throughput: {result['ours_throughput']}")
        print(f"wall {result['wall_s']} s; pymovements tuned: {pm_tuned}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
