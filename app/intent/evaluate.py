"""Honest figures for an intent model: grouped cross-validation next to a dwell baseline.

Both peers get the same windows and the same folds:

- the model: Gaussian naive Bayes over (G1, G2, G3) (:class:`IntentModel`), fitted on
  the training folds, scored by its posterior ``p_intent`` on the held-out fold;
- the dwell-time baseline: confidence = the fraction of a dwell threshold already
  spent on the current fixation, ``min(1, dwell_s / threshold_s)``, the threshold
  chosen on the training folds (the grid value with the lowest Brier score there).

Folds hold out whole groups: recordings, or participants when the sidecars name
several. Figures (scikit-learn): ROC AUC, accuracy at p = 0.5, Brier score and a
10-bin reliability table, pooled over all held-out predictions and per fold.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.metrics import accuracy_score, brier_score_loss, roc_auc_score
from sklearn.model_selection import GroupKFold, LeaveOneGroupOut

from app.controller.intent_model import IntentModel
from app.intent.dataset import Windows

DWELL_GRID_S = np.round(np.arange(0.05, 6.0001, 0.05), 4)
RELIABILITY_BINS = 10
MAX_FOLDS = 10


def dwell_confidence(dwell_s: np.ndarray, threshold_s: float) -> np.ndarray:
    """Fraction of the dwell threshold already spent on the current fixation."""
    return np.minimum(1.0, np.asarray(dwell_s, float) / float(threshold_s))


def fit_dwell_threshold(dwell_s: np.ndarray, y: np.ndarray) -> float:
    """The grid threshold (s) with the lowest Brier score on these windows."""
    briers = [brier_score_loss(y, dwell_confidence(dwell_s, thr)) for thr in DWELL_GRID_S]
    return float(DWELL_GRID_S[int(np.argmin(briers))])


def reliability_table(y: np.ndarray, p: np.ndarray, bins: int = RELIABILITY_BINS) -> list[dict]:
    """Per bin of predicted probability ([0, 0.1), ..., [0.9, 1]): windows, mean
    prediction, observed fraction of intent (None in an empty bin)."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    idx = np.clip(np.digitize(p, edges[1:-1], right=False), 0, bins - 1)
    out = []
    for b in range(bins):
        m = idx == b
        n = int(m.sum())
        out.append(
            {
                "bin_lo": float(edges[b]),
                "bin_hi": float(edges[b + 1]),
                "n": n,
                "mean_p": float(p[m].mean()) if n else None,
                "frac_intent": float(y[m].mean()) if n else None,
            }
        )
    return out


def scores(y: np.ndarray, p: np.ndarray) -> dict[str, Any]:
    """AUC (None with one class only), accuracy at p = 0.5, Brier score."""
    y = np.asarray(y, int)
    p = np.asarray(p, float)
    both = np.unique(y).size == 2
    return {
        "auc": float(roc_auc_score(y, p)) if both else None,
        "accuracy": float(accuracy_score(y, (p >= 0.5).astype(int))),
        "brier": float(brier_score_loss(y, p, pos_label=1)),
    }


def posteriors(model: IntentModel, X: np.ndarray) -> np.ndarray:
    return np.array([model.posterior(row) for row in X], float)


@dataclass
class Evaluation:
    """Pooled figures, per-fold figures and the pooled predictions (for the plot)."""

    pooled: dict[str, Any]
    folds: list[dict[str, Any]] = field(default_factory=list)
    y: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    p_model: np.ndarray = field(default_factory=lambda: np.zeros(0))
    p_dwell: np.ndarray | None = None

    def to_json_data(self) -> dict[str, Any]:
        return {**self.pooled, "folds": self.folds}


def _pooled(y, p_model, p_dwell) -> dict[str, Any]:
    out: dict[str, Any] = {"n_windows": int(len(y)), "n_intent_windows": int(np.sum(y))}
    out.update(scores(y, p_model))
    if p_dwell is not None:
        out.update({f"dwell_{k}": v for k, v in scores(y, p_dwell).items()})
    else:
        out.update({"dwell_auc": None, "dwell_accuracy": None, "dwell_brier": None})
    out["reliability"] = reliability_table(y, p_model)
    out["dwell_reliability"] = None if p_dwell is None else reliability_table(y, p_dwell)
    return out


def cross_validate(windows: Sequence[Windows], *, rate_hz: float, unit: str) -> Evaluation:
    """Grouped cross-validation over the windows' groups (leave one group out with up
    to :data:`MAX_FOLDS` groups, else :data:`MAX_FOLDS`-fold grouped). Needs >= 2 groups."""
    X = np.concatenate([w.X for w in windows])
    y = np.concatenate([w.y for w in windows])
    dwell = np.concatenate([w.dwell_s for w in windows])
    groups = np.concatenate([np.full(len(w.y), w.group, dtype=object) for w in windows])
    names = sorted(set(groups.tolist()))
    if len(names) < 2:
        raise ValueError("cross-validation needs at least 2 groups (recordings or participants)")
    splitter = LeaveOneGroupOut() if len(names) <= MAX_FOLDS else GroupKFold(MAX_FOLDS)
    p_model = np.full(len(y), np.nan)
    p_dwell = np.full(len(y), np.nan)
    folds = []
    for train, test in splitter.split(X, y, groups):
        held = sorted(set(groups[test].tolist()))
        if np.unique(y[train]).size < 2:
            raise ValueError(f"training folds without {held} hold only one class")
        model = IntentModel(rate_hz=rate_hz, unit=unit).fit(X[train], y[train])
        thr = fit_dwell_threshold(dwell[train], y[train])
        p_model[test] = posteriors(model, X[test])
        p_dwell[test] = dwell_confidence(dwell[test], thr)
        fold = {"held_out": held, "n_windows": int(len(test)), "dwell_threshold_s": thr}
        fold.update(scores(y[test], p_model[test]))
        fold.update({f"dwell_{k}": v for k, v in scores(y[test], p_dwell[test]).items()})
        folds.append(fold)
    pooled = _pooled(y, p_model, p_dwell)
    pooled["n_folds"] = len(folds)
    return Evaluation(pooled=pooled, folds=folds, y=y, p_model=p_model, p_dwell=p_dwell)


def evaluate_model(
    model: IntentModel, windows: Sequence[Windows], *, dwell_threshold_s: float | None
) -> Evaluation:
    """Score a fitted model (and the dwell baseline at its training threshold, when
    known) on other recordings; per-recording figures in ``folds``."""
    X = np.concatenate([w.X for w in windows])
    y = np.concatenate([w.y for w in windows])
    dwell = np.concatenate([w.dwell_s for w in windows])
    p_model = posteriors(model, X)
    p_dwell = None if dwell_threshold_s is None else dwell_confidence(dwell, dwell_threshold_s)
    per = []
    for w in windows:
        row: dict[str, Any] = {"recording": w.recording, "n_windows": int(len(w.y))}
        row.update(scores(w.y, posteriors(model, w.X)))
        if dwell_threshold_s is not None:
            pd = dwell_confidence(w.dwell_s, dwell_threshold_s)
            row.update({f"dwell_{k}": v for k, v in scores(w.y, pd).items()})
        per.append(row)
    pooled = _pooled(y, p_model, p_dwell)
    pooled["dwell_threshold_s"] = dwell_threshold_s
    return Evaluation(pooled=pooled, folds=per, y=y, p_model=p_model, p_dwell=p_dwell)
