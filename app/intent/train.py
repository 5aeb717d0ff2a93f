"""Train an intent model on collection recordings and say how good it is.

``train_intent_model`` reads the recordings, labels and windows them
(:mod:`app.intent.dataset`), cross-validates the model against the dwell baseline on the
same folds (:mod:`app.intent.evaluate`), then fits the final model on all windows and
puts the figures in its training summary. ``write_model_files`` writes the model JSON
and the reliability PNG beside it, both or neither.
"""

from __future__ import annotations

import datetime as dt
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.config.controller import IntentSettings
from app.controller.intent_model import (
    FEATURES,
    CrossValidationSummary,
    IntentModel,
    ScreenGeometryRecord,
    TrainingSummary,
)
from app.gaze.config import GazeConfig
from app.intent.dataset import (
    DEFAULT_STRIDE,
    LABEL_RULE,
    Windows,
    labelling_warnings,
    recording_windows,
    resample_recording,
)
from app.intent.evaluate import Evaluation, cross_validate, evaluate_model, fit_dwell_threshold
from app.intent.plot import write_reliability_png
from app.intent.recording import Recording, RecordingError, read_recording


class TrainingError(ValueError):
    """The recordings cannot train a model (the message says why); ``warnings``: what
    was found wrong with the recordings before it failed (often the reason)."""

    def __init__(self, message: str, warnings: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.warnings = list(warnings)


def _check_features_vary(X: np.ndarray, y: np.ndarray) -> None:
    """A Gaussian needs spread: a feature that is the same in every window of a class
    (gaze that never moves, a flat-lined tracker) leaves nothing to fit."""
    for cls, name in ((1, "intent"), (0, "no-intent")):
        spread = X[y == cls].var(axis=0)
        flat = [FEATURES[j] for j in np.flatnonzero(~(spread > 0.0))]
        if flat:
            raise TrainingError(
                f"{'feature' if len(flat) == 1 else 'features'} {', '.join(flat)} "
                f"{'is' if len(flat) == 1 else 'are'} the same in every {name} window (gaze that "
                "never moves?): nothing to fit; check that the tracker's gaze reaches the "
                "recording"
            )


@dataclass
class IntentRun:
    """What train / evaluate produced: the model, figures and warnings."""

    model: IntentModel
    evaluation: Evaluation | None
    recordings: list[Recording]
    warnings: list[str] = field(default_factory=list)
    cv_groups: str = "none"

    @property
    def synthetic_data(self) -> bool:
        return any(r.synthetic for r in self.recordings)

    def report(self) -> dict[str, Any]:
        """Pooled figures at the top level, per-fold lists after them, then the rest."""
        ev = self.evaluation
        out: dict[str, Any] = {} if ev is None else dict(ev.pooled)
        out["folds"] = [] if ev is None else ev.folds
        out.update(
            {
                "cv_groups": self.cv_groups,
                "n_recordings": len(self.recordings),
                "synthetic_data": self.synthetic_data,
                "rate_hz": self.model.rate_hz,
                "unit": self.model.unit,
                "warnings": list(self.warnings),
            }
        )
        return out


def load_recordings(
    paths: Sequence[str | Path],
    *,
    intent_settings: IntentSettings,
    resample_hz: float | None = None,
) -> tuple[list[Recording], list[str]]:
    """Read and check every recording (errors raise, doubtful labelling warns)."""
    if not paths:
        raise TrainingError("no recordings given")
    recs, warnings = [], []
    for p in paths:
        rec = read_recording(p)
        if resample_hz is not None and not np.isclose(rec.rate_hz, resample_hz, rtol=1e-6):
            rec = resample_recording(rec, resample_hz)
        warnings.extend(rec.warnings)
        warnings.extend(
            labelling_warnings(
                rec,
                window_s=intent_settings.window_s,
                max_untracked_s=intent_settings.tracking_loss_s,
            )
        )
        recs.append(rec)
    names = [r.name for r in recs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TrainingError(f"recordings named more than once: {', '.join(dup)}")
    return recs, warnings


def common_rate_hz(recs: Sequence[Recording], *, window_s: float) -> float:
    """The rate all recordings share (nominal from the sidecars; estimates within 1 %)."""
    nominal = [r.rate_hz for r in recs if r.sidecar is not None]
    rate = (
        float(np.median(nominal))
        if nominal
        else round(float(np.median([r.rate_hz for r in recs])), 3)
    )
    for r in recs:
        if abs(r.rate_hz - rate) > 0.01 * rate or round(window_s * r.rate_hz) != round(
            window_s * rate
        ):
            raise TrainingError(
                f"{r.name} is at {r.rate_hz:g} Hz, the others at {rate:g} Hz: G3 depends on "
                "the rate; train them separately or resample (--resample HZ)"
            )
    return rate


def _groups(recs: Sequence[Recording]) -> tuple[str, list[str]]:
    parts = {r.participant for r in recs}
    if None not in parts and len(parts) >= 2:
        return "participant", [str(r.participant) for r in recs]
    return "recording", [r.name for r in recs]


def _screen(recs: Sequence[Recording], warnings: list[str]) -> ScreenGeometryRecord | None:
    screens = {r.sidecar.screen for r in recs if r.sidecar is not None}
    if len(screens) == 1 and all(r.sidecar is not None for r in recs):
        return next(iter(screens))
    if len(screens) > 1:
        warnings.append("the recordings were made on different screens: no screen geometry saved")
    return None


def windows_of(
    recs: Sequence[Recording], *, unit: str, stride: int, gaze_config: GazeConfig,
    intent_settings: IntentSettings,
    groups: Sequence[str] | None = None,
) -> list[Windows]:  # fmt: skip
    out = []
    for k, rec in enumerate(recs):
        w = recording_windows(
            rec, unit=unit, stride=stride, gaze_config=gaze_config,
            intent_settings=intent_settings,
            group=None if groups is None else groups[k],
        )  # fmt: skip
        if len(w.y) == 0:
            raise TrainingError(
                f"{rec.name}: shorter than one {intent_settings.window_s:g} s window of valid gaze"
            )
        out.append(w)
    return out


def train_intent_model(
    paths: Sequence[str | Path],
    *,
    unit: str = "px",
    stride: int = DEFAULT_STRIDE,
    gaze_config: GazeConfig | None = None,
    intent_settings: IntentSettings | None = None,
    resample_hz: float | None = None,
) -> IntentRun:
    """Cross-validate, then fit on everything; the figures go in ``model.training``.
    ``gaze_config`` and ``intent_settings`` are the runtime's (``gaze``,
    ``controller.intent`` of the system config): the windows are built as it builds them."""
    cfg = gaze_config if gaze_config is not None else GazeConfig()
    isets = intent_settings if intent_settings is not None else IntentSettings()
    recs, warnings = load_recordings(paths, intent_settings=isets, resample_hz=resample_hz)
    try:
        return _train(recs, warnings, unit=unit, stride=stride, cfg=cfg, isets=isets)
    except TrainingError as exc:
        raise TrainingError(str(exc), warnings) from None


def _train(recs, warnings: list[str], *, unit, stride, cfg, isets) -> IntentRun:
    rate = common_rate_hz(recs, window_s=isets.window_s)
    kind, groups = _groups(recs)
    wins = windows_of(recs, unit=unit, stride=stride, gaze_config=cfg, intent_settings=isets,
                      groups=groups)  # fmt: skip
    X = np.concatenate([w.X for w in wins])
    y = np.concatenate([w.y for w in wins])
    if np.unique(y).size < 2:
        raise TrainingError("the windows hold one class only: no intent or no non-intent windows")
    _check_features_vary(X, y)
    evaluation = None
    if len(set(groups)) >= 2:
        try:
            evaluation = cross_validate(wins, rate_hz=rate, unit=unit)
        except ValueError as exc:
            raise TrainingError(f"cross-validation: {exc}") from None
    else:
        kind = "none"
        warnings.append(
            "one recording (one group): no cross-validation, so no honest figures; record "
            "more runs (or participants) to get them"
        )
    dwell = np.concatenate([w.dwell_s for w in wins])
    synthetic = any(r.synthetic for r in recs)
    if synthetic and not all(r.synthetic for r in recs):
        warnings.append("simulated and recorded data are mixed: the model is marked synthetic")
    screen = _screen(recs, warnings)
    cv = None
    if evaluation is not None:
        p = evaluation.pooled
        cv = CrossValidationSummary(
            **{
                k: p[k]
                for k in ("auc", "accuracy", "brier", "dwell_auc", "dwell_accuracy", "dwell_brier")
            },  # fmt: skip
            n_folds=p["n_folds"],
            folds=evaluation.folds,
        )
    summary = TrainingSummary(
        recordings=[r.name for r in recs],
        participants=sorted({r.participant for r in recs if r.participant is not None}),
        n_windows=int(len(y)),
        n_intent_windows=int(y.sum()),
        n_presses=int(sum(r.press_indices.size for r in recs)),
        stride_samples=int(stride),
        label_rule=LABEL_RULE,
        cv_groups=kind,  # type: ignore[arg-type]
        n_folds=0 if evaluation is None else int(evaluation.pooled["n_folds"]),
        cv=cv,
        dwell_threshold_s=fit_dwell_threshold(dwell, y),
        synthetic_data=synthetic,
        created_utc=dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        warnings=warnings,
    )
    model = IntentModel(
        rate_hz=rate,
        unit=unit,
        window_s=isets.window_s,
        screen=screen,
        training=summary,
        metadata={
            "synthetic": synthetic,
            "source": "gazeguide intent train"
            + (" (SIMULATED recordings)" if synthetic else " (recorded gaze)"),
        },
    ).fit(X, y)
    return IntentRun(model=model, evaluation=evaluation, recordings=recs, warnings=warnings,
                     cv_groups=kind)  # fmt: skip


def evaluate_intent_model(
    model: IntentModel,
    paths: Sequence[str | Path],
    *,
    stride: int = DEFAULT_STRIDE,
    gaze_config: GazeConfig | None = None,
    intent_settings: IntentSettings | None = None,
    resample: bool = False,
) -> IntentRun:
    """Score a saved model on other recordings (rate and unit must match the model's
    unless ``resample``: then the recordings are resampled to the model's rate)."""
    cfg = gaze_config if gaze_config is not None else GazeConfig()
    isets = intent_settings if intent_settings is not None else IntentSettings()
    if abs(model.window_s - isets.window_s) > 1e-9:
        raise TrainingError(
            f"the model was trained on {model.window_s:g} s windows, the config says "
            f"{isets.window_s:g} s (controller.intent.window_s)"
        )
    target = model.rate_hz if resample else None
    recs, warnings = load_recordings(paths, intent_settings=isets, resample_hz=target)
    for r in recs:
        model.ensure_compatible(r.rate_hz, model.unit)
    wins = windows_of(recs, unit=model.unit, stride=stride, gaze_config=cfg,
                      intent_settings=isets)  # fmt: skip
    thr = None if model.training is None else model.training.dwell_threshold_s
    if thr is None:
        warnings.append("the model has no dwell threshold from training: no dwell baseline")
    evaluation = evaluate_model(model, wins, dwell_threshold_s=thr)
    return IntentRun(model=model, evaluation=evaluation, recordings=recs, warnings=warnings,
                     cv_groups="none")  # fmt: skip


def reliability_png_path(model_path: Path) -> Path:
    return model_path.with_name(model_path.stem + ".reliability.png")


def plot_title(run: IntentRun, what: str) -> str:
    label = "SIMULATION (synthetic recordings)" if run.synthetic_data else "recorded gaze"
    return f"{what}: {len(run.recordings)} recordings, {label}"


def write_model_files(run: IntentRun, model_path: Path, *, overwrite: bool = False) -> list[Path]:
    """Write the model JSON and (when there are figures) its reliability PNG; both go
    to temporary files first and are renamed into place together."""
    model_path = Path(model_path)
    png = reliability_png_path(model_path)
    targets = [model_path] + ([png] if run.evaluation is not None else [])
    if not overwrite:
        for p in targets:
            if p.exists():
                raise TrainingError(f"{p} exists already (use --force to overwrite)")
    model_path.parent.mkdir(parents=True, exist_ok=True)
    tmps: list[str] = []
    try:
        fd, tmp_model = tempfile.mkstemp(dir=model_path.parent, prefix=".model.", suffix=".tmp")
        tmps.append(tmp_model)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(run.model.to_json() + "\n")
        IntentModel.from_json(Path(tmp_model).read_text(encoding="utf-8"))  # it loads back
        if run.evaluation is not None:
            fd, tmp_png = tempfile.mkstemp(dir=model_path.parent, prefix=".plot.", suffix=".tmp")
            os.close(fd)
            tmps.append(tmp_png)
            write_reliability_png(
                run.evaluation, Path(tmp_png), title=plot_title(run, "cross-validated")
            )
        for tmp, target in zip(tmps, targets, strict=True):
            os.replace(tmp, target)
        tmps = []
    finally:
        for tmp in tmps:
            Path(tmp).unlink(missing_ok=True)
    return targets


def load_model_file(path: str | Path) -> IntentModel:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror})") from None
    return IntentModel.from_json(text)
