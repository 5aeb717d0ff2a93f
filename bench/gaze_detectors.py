"""Fixation detectors side by side: our filter vs the field's, on hand-labelled real data
(``--data DIR``) and on simulated recordings.

**Real data** (``--data DIR``, the folder of ``lookAtPoint_EL_S*.csv.gz``; see
:mod:`gaze_real` for the data set, the class mapping, the rates and the remote-noise
condition): Cohen's kappa of fixation vs not against the expert's labels, per recording
and pooled (all samples of the recordings concatenated), a second kappa with the human's
PSO samples left out, and event-level figures (fixation count and median duration
against the human's, onset/offset error in ms). ``lookAtPoint_EL_S3`` (approximate
labels) is never scored. Recording-wise cross-validation (:data:`gaze_real.FOLDS`): fold A
(tune S1, S2; report S4, S5, S6) chose our defaults (``--tune``, :mod:`gaze_tune`) and the
peers' tuned settings; the headline figures are pooled over fold A's report recordings.
``--tune`` also shows fold B's choice (tune S4-S6) and what it scores on S1-S2. The rule's
structure (speed over a time span, the settling rule, the noise window's length) was
developed while looking at all five scored recordings and the simulation; the grid of
:mod:`gaze_tune` then fixed the values on fold A's tuning recordings only (with the
simulated tuning seeds as a constraint: nothing may be lost there).
How each rule was made, on which recordings each was decided, and what was tried and
dropped, session by session: ``docs/fixation_history.md`` (its last section holds this
docstring's earlier account, moved there unchanged).

**Simulated data** (:mod:`app.gaze.synthetic`; generator fixed before any tuning): two
tracker profiles, ``remote-60Hz`` (~0.3 deg RMS, AR-correlated noise) and ``lab-500Hz``
(~0.03 deg RMS), with drift, microsaccades (part of the fixation in this truth),
blinks, data loss, one-eye-invalid samples, dropped rows and timestamp jitter; kappa over
the samples the tracker reports valid, report seeds 100 onwards, tuning seeds 0-9.

Detectors (each gets the same samples; lost samples as NaN / its missing marker):

- ``ours``: :func:`app.gaze.fixation.label_recording` with the default
  :class:`FixationConfig` (one parameter set for every rate and tracker, the same as
  ``configs/gaze.yaml`` and plain ``gazeguide gaze detect``) and the screen geometry:
  the final labels that the online ``push()`` reports one valid sample later.
  ``ours/online``: the same filter with no decision delay, final when a sample arrives.
- ``pm-ivt`` / ``pm-idt`` / ``pm-ihmm``: pymovements I-VT, I-DT, I-HMM on positions in deg
  (velocities: pymovements' ``pos2vel``, method "smooth"), timesteps in ms.
  ``default``: documented defaults (I-VT 20 deg/s, I-DT 1.0 deg, 100 ms minimum
  duration). ``tuned``: the main threshold and minimum duration picked from
  :data:`gaze_peers.PM_GRIDS` (I-VT 5-200 deg/s with 0-100 ms, I-DT 0.1-4 deg with
  0-150 ms; I-HMM, which has no threshold, 0-100 ms; widened in session 5 until no
  choice sat on a movable edge) for each condition (rate, profile,
  noise) on the tuning data (real: fold A's tuning recordings S1, S2; simulated: tuning
  seeds 0-1), an advantage over our one set.
  I-DT refuses irregular timesteps, so it runs on sample indices (durations in samples).
- ``remodnav``: ``default``: its defaults (designed for >= 250 Hz; it refuses 120 and
  60 Hz, its Savitzky-Golay window being too short). ``rate``: filter lengths (documented
  in seconds) set to at least 3 samples at the data's rate, and below 250 Hz
  ``noise_factor`` raised as its help says ("increase for noisy data"). PURS (pursuit)
  counts as fixation (no recording here has pursuit; the favourable reading for it).
- ``i2mc``: ``default``: its defaults (which refuse rates where 0.2 s holds too few
  samples for its Chebyshev filter; the error says to lower ``chebyOrder`` or turn
  ``downsampFilter`` off). ``rate``: downsampling levels that divide the rate, and
  ``downsampFilter`` off where the error message asks for it.

Run: ``.venv/bin/python bench/gaze_detectors.py [--json] [--data DIR] [--tune]
[--skip-synthetic] [--skip-slow-peers]``; ``--errors [REC,...] [--conditions ...]``: where
ours and remodnav disagree with the expert (:mod:`gaze_errors`). Timings depend on machine
load; say under what load they were measured. ``samples_per_s`` is wall-clock;
``samples_per_cpu_s`` divides by this process's CPU time (closer to an idle core's figure
on a shared machine).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.metrics import cohen_kappa_score

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# the data, peer and tuning modules this benchmark is built from (libraries, not benchmarks)
sys.path.insert(0, str(Path(__file__).resolve().parent / "gaze_lib"))

import gaze_errors  # noqa: E402
import gaze_real  # noqa: E402
import gaze_speed  # noqa: E402
import gaze_tables  # noqa: E402
import gaze_tune  # noqa: E402
from gaze_peers import peers, run_remodnav, same_as, tune_pm  # noqa: E402
from gaze_real import Trace  # noqa: E402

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
SLOW_PEERS = ("i2mc/default", "i2mc/rate")


def trace_of(rec: SyntheticRecording) -> Trace:
    names = np.where(rec.truth == TRUE_FIXATION, "fixation", "saccade").astype(object)
    return Trace(f"seed-{rec.profile.name}", rec.t_s, rec.x_px, rec.y_px, rec.valid,
                 rec.geometry, rec.profile.rate_hz, names, rec.valid.copy())  # fmt: skip


def run_ours(tr: Trace, config: FixationConfig | None = None) -> np.ndarray:
    lab = label_recording(tr.t_s, tr.x_px, tr.y_px, tr.valid, config=config, geometry=tr.geometry)
    return lab == FIXATION


def detectors(pm_tuned: dict[str, dict]):
    out = {
        "ours": lambda tr: run_ours(tr),
        "ours/online": lambda tr: run_ours(tr, FixationConfig(decision_delay_samples=0)),
    }
    out.update(peers(pm_tuned))
    return out


def pooled_kappa(traces: list[Trace], masks: list[np.ndarray], *, drop_pso=False) -> float:
    h, d = [], []
    for tr, m in zip(traces, masks, strict=True):
        keep = tr.scored & ((tr.human != "pso") if drop_pso else True)
        h.append(tr.human[keep] == "fixation")
        d.append(np.asarray(m, bool)[keep])
    return float(cohen_kappa_score(np.concatenate(h), np.concatenate(d)))


def evaluate(
    dets, traces: dict[str, Trace], report: tuple[str, ...], *, events: bool, reuse=None
) -> dict:
    """Every detector on every trace: per-recording kappa, pooled over ``report``.
    ``reuse(name)`` names an earlier detector with the same settings (its result is
    copied, marked ``same_settings_as``)."""
    out: dict = {}
    for name, fn in dets.items():
        twin = reuse(name) if reuse is not None else None
        if twin is not None and twin in out:
            out[name] = {**out[twin], "same_settings_as": twin}
            continue
        masks, elapsed, cpu, err = {}, 0.0, 0.0, None
        for rn, tr in traces.items():
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                masks[rn] = fn(tr)
            except Exception as exc:  # a detector that refuses the data scores nothing
                err = f"{type(exc).__name__}: {str(exc).strip()[:160]}"
                break
            elapsed += time.perf_counter() - t0
            cpu += time.process_time() - c0
        if err is not None:
            out[name] = {"error": err}
            continue
        rep = [traces[r] for r in report]
        rep_masks = [masks[r] for r in report]
        n = int(sum(tr.t_s.size for tr in traces.values()))
        row = {
            "kappa_pooled": round(pooled_kappa(rep, rep_masks), 4),
            "kappa_per_recording": {
                r: round(gaze_real.kappa(traces[r], masks[r]), 4) for r in traces
            },
            "samples_per_s": round(n / max(elapsed, 1e-9)),
            "samples_per_cpu_s": round(n / max(cpu, 1e-9)),
        }
        if events:
            row["kappa_no_pso_pooled"] = round(pooled_kappa(rep, rep_masks, drop_pso=True), 4)
            row["events"] = gaze_real.pooled_events(
                [gaze_real.event_figures(tr, m) for tr, m in zip(rep, rep_masks, strict=True)]
            )
        out[name] = row
    return out


def _wanted(name: str, only: tuple[str, ...]) -> bool:
    return not only or any(name == o or name.startswith(o + "/") for o in only)


def real_condition(
    cond: str, trs: dict[str, Trace], skip: tuple[str, ...], only: tuple[str, ...] = ()
) -> dict:
    """One rate / noise condition: peers tuned on fold A's tuning recordings, every
    detector scored on its report recordings (ours on every scored recording too)."""
    fold = gaze_real.FOLDS["A"]
    report = {n: trs[n] for n in fold["report"]}
    rate = next(iter(trs.values())).rate_hz
    methods = tuple(m for m in ("ivt", "idt", "ihmm") if _wanted(f"pm-{m}/tuned", only))
    pm_tuned = tune_pm([trs[n] for n in fold["tune"]], gaze_real.kappa, methods)
    dets = {k: v for k, v in detectors(pm_tuned).items() if k not in skip and _wanted(k, only)}
    ours = {k: v for k, v in dets.items() if k.startswith("ours")}
    others = {k: v for k, v in dets.items() if not k.startswith("ours")}
    per = evaluate(ours, trs, fold["report"], events=True)
    per.update(evaluate(others, report, fold["report"], events=True,
                        reuse=lambda name: same_as(name, rate, pm_tuned)))  # fmt: skip
    return {
        "rate_hz": rate,
        "samples_report": int(sum(t.t_s.size for t in report.values())),
        "pm_tuned_params": pm_tuned,
        "detectors": per,
    }


def _condition_job(args):
    return args[0], real_condition(*args)


def real_data(
    data_dir: Path,
    skip: tuple[str, ...],
    jobs: int = 1,
    only: tuple[str, ...] = (),
    conditions: tuple[str, ...] = (),
) -> dict:
    traces = {n: gaze_real.load(data_dir, n) for n in gaze_real.SCORED}
    fold = gaze_real.FOLDS["A"]
    result: dict = {
        "data": "lookAtPoint_EL (Zemblys et al. 2018, MIT), hand-labelled by an expert",
        "tracker": "SR Research EyeLink 1000, 1000 Hz as recorded",
        "scored_recordings": list(gaze_real.SCORED),
        "left_out": gaze_real.LEFT_OUT,
        "tune_recordings": list(fold["tune"]),
        "report_recordings": list(fold["report"]),
        "conditions": {},
    }
    work = [
        (c, trs, skip, only)
        for c, trs in gaze_real.conditions(traces).items()
        if not conditions or c in conditions
    ]
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            done = dict(pool.map(_condition_job, work))
    else:
        done = dict(map(_condition_job, work))
    result["conditions"] = {w[0]: done[w[0]] for w in work}
    return result


def simulated(seeds: range, skip: tuple[str, ...], only: tuple[str, ...] = ()) -> dict:
    out: dict = {"report_seeds": list(seeds), "tune_seeds": list(TUNE_SEEDS), "datasets": {}}
    out["pm_tuned_params"] = {}
    for prof in (REMOTE_60HZ, LAB_500HZ):
        tune = [trace_of(generate_recording(prof, duration_s=DURATION_S[prof.name], seed=s))
                for s in TUNE_SEEDS[:2]]  # fmt: skip
        methods = tuple(m for m in ("ivt", "idt", "ihmm") if _wanted(f"pm-{m}/tuned", only))
        pm_tuned = tune_pm(tune, gaze_real.kappa, methods)
        out["pm_tuned_params"][prof.name] = pm_tuned
        traces = {
            f"seed{s}": trace_of(generate_recording(prof, duration_s=DURATION_S[prof.name], seed=s))
            for s in seeds
        }
        dets = {k: v for k, v in detectors(pm_tuned).items() if k not in skip and _wanted(k, only)}

        def reuse(name, r=prof.rate_hz, pt=pm_tuned):
            return same_as(name, r, pt)

        per = evaluate(dets, traces, tuple(traces), events=False, reuse=reuse)
        for row in per.values():
            if "kappa_per_recording" in row:
                ks = list(row["kappa_per_recording"].values())
                row["kappa_mean"] = round(float(np.mean(ks)), 4)
                row["kappa_min"] = round(float(np.min(ks)), 4)
        out["datasets"][prof.name] = {
            "rate_hz": prof.rate_hz,
            "samples": int(sum(t.t_s.size for t in traces.values())),
            "detectors": per,
        }
    return out


def tune(data_dir: Path) -> dict:
    """The grid of :mod:`gaze_tune`: each fold's choice and what it scores on the other
    recordings."""
    traces = {n: gaze_real.load(data_dir, n) for n in gaze_real.SCORED}
    by_rate = {
        r: {n: gaze_real.at_rate(t, r) for n, t in traces.items()} for r in gaze_real.RATES_HZ
    }
    sim = {
        p.name: [generate_recording(p, duration_s=DURATION_S[p.name], seed=s) for s in TUNE_SEEDS]
        for p in (REMOTE_60HZ, LAB_500HZ)
    }

    def kappa_sim(rec, cfg):
        lab = label_recording(rec.t_s, rec.x_px, rec.y_px, rec.valid, config=cfg,
                              geometry=rec.geometry)  # fmt: skip
        m = rec.valid
        return float(cohen_kappa_score(rec.truth[m] == TRUE_FIXATION, lab[m] == FIXATION))

    rows = gaze_tune.score_grid(by_rate, sim, gaze_real.kappa, kappa_sim)
    out = {"grid": gaze_tune.GRID, "folds": {}}
    for f, d in gaze_real.FOLDS.items():
        params, margin = gaze_tune.choose(rows, d["tune"])
        real = next(r for p, r, _ in rows if p == params)
        sim_k = next(s for p, _, s in rows if p == params)
        out["folds"][f] = {
            "tune": list(d["tune"]),
            "report": list(d["report"]),
            "chosen": params,
            "worst_margin_on_tune": round(margin, 4),
            "kappa_mean_report": {
                r: round(float(np.mean([real[r][n] for n in d["report"]])), 4) for r in real
            },
            "simulated_tune_seeds": {p: round(k, 4) for p, k in sim_k.items()},
        }
    return out


#: each peer's package (the ``bench`` extra of pyproject.toml), by detector-name prefix
PEER_PACKAGES = {"pm-": "pymovements", "remodnav": "remodnav", "i2mc": "I2MC"}


def missing_peer_packages(names: tuple[str, ...], skip: tuple[str, ...]) -> list[str]:
    """The peers' packages that ``names`` (empty: every detector, less ``skip``) need and
    that are not installed."""
    need = set()
    for prefix, package in PEER_PACKAGES.items():
        wanted = [n for n in names if n.startswith(prefix)] if names else [prefix]
        if prefix == "i2mc" and not names and set(SLOW_PEERS) <= set(skip):
            wanted = []
        if wanted:
            need.add(package)
    return sorted(p for p in need if importlib.util.find_spec(p) is None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--data", type=Path, help="folder of lookAtPoint_EL_S*.csv.gz (real data)")
    ap.add_argument("--seeds", type=int, default=3, help="simulated report recordings per profile")
    ap.add_argument("--seed0", type=int, default=REPORT_SEED0, help="first simulated report seed")
    ap.add_argument("--tune", action="store_true", help="grid-search our filter (needs --data)")
    ap.add_argument("--skip-synthetic", action="store_true", help="real data only")
    ap.add_argument("--skip-slow-peers", action="store_true", help=f"leave out {SLOW_PEERS}")
    ap.add_argument("--jobs", type=int, default=1, help="real-data conditions run in parallel")
    ap.add_argument(
        "--detectors", default="", help="comma list of detectors (e.g. ours,remodnav); all if empty"
    )
    ap.add_argument(
        "--conditions", default="", help="comma list of real-data conditions (e.g. 60Hz); all"
    )
    ap.add_argument("--errors", nargs="?", const="", help="disagreements by class (gaze_errors) on "
                    "these recordings (comma list; fold A's tuning ones if empty)")  # fmt: skip
    ap.add_argument("--skip-throughput", action="store_true", help="no speed measurement")
    args = ap.parse_args(argv)
    logging.getLogger("remodnav").setLevel(logging.ERROR)
    # pymovements' I-DT warns on every all-NaN window (lost data); the count says nothing
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="pymovements")
    if args.data is not None and not args.data.is_dir():
        ap.error(f"--data {args.data}: not a folder")
    t_start = time.perf_counter()
    if args.tune:
        if args.data is None:
            ap.error("--tune needs --data")
        result = tune(args.data)
        print(json.dumps(result, indent=None if args.json else 1))
        return 0
    if args.errors is not None:
        if args.data is None:
            ap.error("--errors needs --data")
        recs = tuple(r for r in args.errors.split(",") if r) or gaze_real.FOLDS["A"]["tune"]
        conds = tuple(c for c in args.conditions.split(",") if c) or ("1000Hz",)
        if missing_peer_packages(("remodnav",), ()):
            ap.error("--errors compares with remodnav: .venv/bin/pip install -e '.[bench]'")
        dets = {"ours": run_ours, "remodnav/rate": lambda tr: run_remodnav(tr, "rate")}
        result = gaze_errors.report(args.data, recs, conds, dets)
        print(json.dumps(result, indent=None if args.json else 1))
        return 0
    skip = SLOW_PEERS if args.skip_slow_peers else ()
    result: dict = {}
    only = tuple(d for d in args.detectors.split(",") if d)
    missing = missing_peer_packages(only, skip)
    if missing:  # a table of import errors would read as peers that refuse the data
        ap.error(
            f"the peers need the bench extra, not installed here ({', '.join(missing)}): "
            ".venv/bin/pip install -e '.[bench]', or --detectors ours,ours/online"
        )
    if args.data is not None:
        conds = tuple(c for c in args.conditions.split(",") if c)
        result["real"] = real_data(args.data, skip, args.jobs, only, conds)
    if not args.skip_synthetic:
        result["simulated"] = simulated(range(args.seed0, args.seed0 + args.seeds), skip, only)
    if not args.skip_throughput:
        result["ours_throughput"] = gaze_speed.throughput()
    result["wall_s"] = round(time.perf_counter() - t_start, 1)
    if args.json:
        print(json.dumps(result))
        return 0
    gaze_tables.print_tables(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
