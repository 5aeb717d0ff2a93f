"""``gazeguide intent ...``: train and evaluate intent models on collection recordings.

- ``gazeguide intent train REC.csv... -o model.json [--json]``: label (SPEC 3), window
  as the runtime does, cross-validate grouped by recording (by participant when the
  sidecars name several) next to a dwell-time baseline, fit on everything, write the
  model and ``model.reliability.png`` beside it.
- ``gazeguide intent evaluate model.json REC.csv... [--json] [--resample]``: score a
  saved model on other recordings with the same figures.
- ``gazeguide intent simulate OUT_DIR``: write SIMULATED collection recordings (the
  simulated eye doing the protocol), to try the workflow without a tracker.

Errors (a malformed recording, a bad model file, a rate or unit mismatch) are printed
naming the problem, exit code 2, and nothing is written. Warnings go to stderr (and
into the JSON's ``warnings``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from app.config.base import ConfigError
from app.controller.intent_model import IntentModelError

_COMPARE = (("ROC AUC", "auc"), ("accuracy at p = 0.5", "accuracy"), ("Brier score", "brier"))


def _fmt(v: Any) -> str:
    return "  n/a" if v is None else f"{v:.3f}"


def _print_report(report: dict, *, header: str) -> None:
    out = sys.stdout
    print(header, file=out)
    print(f"{'':22s}{'model':>10s}{'dwell baseline':>16s}", file=out)
    for name, key in _COMPARE:
        print(f"{name:22s}{_fmt(report.get(key)):>10s}{_fmt(report.get('dwell_' + key)):>16s}",
              file=out)  # fmt: skip
    rel, drel = report.get("reliability"), report.get("dwell_reliability")
    if rel:
        print("reliability (10 bins of predicted P(intent)):", file=out)
        print(f"  {'bin':>11s}{'n':>8s}{'mean p':>8s}{'obs':>7s}   |  dwell{'n':>6s}{'mean p':>8s}"
              f"{'obs':>7s}", file=out)  # fmt: skip
        for k, b in enumerate(rel):
            d = drel[k] if drel else {"n": 0, "mean_p": None, "frac_intent": None}
            print(
                f"  {b['bin_lo']:.1f}-{b['bin_hi']:.1f}{'':4s}{b['n']:>8d}{_fmt(b['mean_p']):>8s}"
                f"{_fmt(b['frac_intent']):>7s}   |  {d['n']:>11d}{_fmt(d['mean_p']):>8s}"
                f"{_fmt(d['frac_intent']):>7s}",
                file=out,
            )
    for f in report.get("folds", []):
        label = f.get("held_out", f.get("recording"))
        print(f"  fold {label}: n {f['n_windows']}, AUC {_fmt(f['auc'])} (dwell "
              f"{_fmt(f.get('dwell_auc'))}), Brier {_fmt(f['brier'])} (dwell "
              f"{_fmt(f.get('dwell_brier'))})", file=out)  # fmt: skip


def _config(args):
    """The runtime's gaze config and intent settings, from the system config."""
    from app.system.cli_args import system_config_from_args

    cfg = system_config_from_args(args)
    return cfg.gaze, cfg.controller.intent


def _warn(warnings) -> None:
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)


def cmd_train(args) -> int:
    from app.intent.recording import RecordingError
    from app.intent.train import TrainingError, train_intent_model, write_model_files

    try:
        gaze, isets = _config(args)
        run = train_intent_model(
            args.recordings, unit=args.unit, stride=args.stride, gaze_config=gaze,
            intent_settings=isets, resample_hz=args.resample,
        )  # fmt: skip
        written = write_model_files(run, Path(args.output), overwrite=args.force)
    except (RecordingError, TrainingError, IntentModelError, ConfigError, OSError) as exc:
        _warn(getattr(exc, "warnings", ()))  # what was wrong with the recordings, first
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _warn(run.warnings)
    sys.stderr.flush()
    report = run.report()
    report["model"] = str(written[0])
    report["plot"] = str(written[1]) if len(written) > 1 else None
    report["dwell_threshold_s"] = run.model.training.dwell_threshold_s  # type: ignore[union-attr]
    if args.json:
        print(json.dumps(report))
        return 0
    data = "SIMULATED, synthetic" if run.synthetic_data else "recorded gaze"
    _print_report(
        report,
        header=(
            f"intent model, {report['n_recordings']} recordings ({data}), "
            f"{report.get('n_windows', run.model.training.n_windows)} windows, "  # type: ignore[union-attr]
            f"{run.model.rate_hz:g} Hz, {run.model.unit}; cross-validated by {run.cv_groups}, "
            f"{report.get('n_folds', 0)} folds"
        ),
    )
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_evaluate(args) -> int:
    from app.intent.plot import write_reliability_png
    from app.intent.recording import RecordingError
    from app.intent.train import (
        TrainingError,
        evaluate_intent_model,
        load_model_file,
        plot_title,
    )

    try:
        gaze, isets = _config(args)
        model = load_model_file(args.model)
        run = evaluate_intent_model(
            model, args.recordings, stride=args.stride, gaze_config=gaze, intent_settings=isets,
            resample=args.resample,
        )  # fmt: skip
        if args.plot:
            write_reliability_png(
                run.evaluation, Path(args.plot), title=plot_title(run, "held-out")
            )  # type: ignore[arg-type]
    except (RecordingError, TrainingError, IntentModelError, ConfigError, OSError) as exc:
        _warn(getattr(exc, "warnings", ()))  # what was wrong with the recordings, first
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _warn(run.warnings)
    report = run.report()
    report["model"] = str(args.model)
    report["model_synthetic"] = model.synthetic
    if args.json:
        print(json.dumps(report))
        return 0
    data = "SIMULATED, synthetic" if run.synthetic_data else "recorded gaze"
    _print_report(
        report,
        header=(
            f"{args.model} on {report['n_recordings']} recordings ({data}), "
            f"{report['n_windows']} windows"
        ),
    )
    return 0


def cmd_simulate(args) -> int:
    from app.intent.simulate import write_simulated_recordings

    try:
        paths = write_simulated_recordings(
            Path(args.output_dir), sessions=args.sessions, presses=args.presses, seed=args.seed,
            participants=args.participants,
        )  # fmt: skip
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"written": [str(p) for p in paths], "synthetic": True}))
    return 0


def _common(p) -> None:
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--stride", type=int, default=3, help="samples between windows (default 3)")
    from app.system.cli_args import add_config_arguments

    add_config_arguments(p)  # the runtime's gaze and controller.intent settings


def register(subparsers) -> None:
    intent = subparsers.add_parser("intent", help="intent model: train, evaluate, simulate")
    sub = intent.add_subparsers(dest="intent_command", metavar="INTENT_COMMAND")
    intent.set_defaults(func=lambda a: (intent.print_help(), 2)[1])
    fmt = argparse.RawDescriptionHelpFormatter
    t = sub.add_parser("train", help="train on recordings, cross-validated against a dwell "
                       "baseline", description=__doc__, formatter_class=fmt)  # fmt: skip
    t.add_argument("recordings", nargs="+", metavar="RECORDING.csv",
                   help="collection runs (CSV with a JSON sidecar each)")  # fmt: skip
    t.add_argument("-o", "--output", required=True, metavar="model.json",
                   help="the model file to write (the reliability PNG goes beside it)")  # fmt: skip
    t.add_argument("--unit", choices=("px", "deg"), default="px",
                   help="feature unit (deg needs the screen geometry in the sidecars)")  # fmt: skip
    t.add_argument("--resample", type=float, metavar="HZ",
                   help="resample recordings at another rate to HZ first")  # fmt: skip
    t.add_argument("--force", action="store_true", help="overwrite existing output files")
    _common(t)
    t.set_defaults(func=cmd_train)
    e = sub.add_parser("evaluate", help="score a saved model on other recordings",
                       description=__doc__, formatter_class=fmt)  # fmt: skip
    e.add_argument("model", metavar="model.json", help="a saved model file")
    e.add_argument("recordings", nargs="+", metavar="RECORDING.csv",
                   help="collection runs to score it on")  # fmt: skip
    e.add_argument("--resample", action="store_true",
                   help="resample recordings to the model's rate instead of refusing")  # fmt: skip
    e.add_argument("--plot", metavar="OUT.png", help="write a reliability diagram")
    _common(e)
    e.set_defaults(func=cmd_evaluate)
    s = sub.add_parser("simulate", help="write SIMULATED collection recordings (synthetic)")
    s.add_argument("output_dir", metavar="OUT_DIR", help="folder for the CSV + JSON pairs")
    s.add_argument("--sessions", type=int, default=8, help="recordings to write")
    s.add_argument("--presses", type=int, default=12, help="space presses per recording")
    s.add_argument("--participants", type=int, default=4, help="sessions are spread over them")
    s.add_argument("--seed", type=int, default=1, help="random seed of the simulated eye")
    s.set_defaults(func=cmd_simulate)
