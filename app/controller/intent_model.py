"""The intent model (SPEC 3) and its file: Gaussian naive Bayes over (G1, G2, G3).

Fitted with scikit-learn, evaluated in closed form (plain floats, no scikit-learn at
predict time) and saved as plain JSON; nothing is ever unpickled. The file records what
a model can only be used with: the gaze rate and unit (px or deg) it was trained at,
the window length, the screen geometry of the recordings, and a training summary (the
cross-validated figures). Loading validates the whole file against a schema
(:class:`IntentModelFile`) and refuses anything else with a message naming the field.

Fields added after the first format (``window_s``, ``screen``, ``training``) are
optional, so a model fitted with ``IntentModel().fit`` and saved by an older
``to_json`` still loads.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt, ValidationError

MODEL_FORMAT = "gazeguide.intent_model.gnb/1"
UNITS = ("px", "deg")
CLASSES = ("no_intent", "intent")
FEATURES = ("g1", "g2", "g3")
DEFAULT_WINDOW_S = 2.0

Number = StrictFloat | StrictInt
Row3 = list[Number]


class IntentModelError(ValueError):
    """An intent model is invalid or does not fit the data it is used on."""


class ScreenGeometryRecord(BaseModel):
    """The screen the training recordings were made on (px; cm and distance if known)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    width_px: StrictInt = Field(gt=0)
    height_px: StrictInt = Field(gt=0)
    width_cm: Number | None = Field(None, gt=0)
    height_cm: Number | None = Field(None, gt=0)
    distance_cm: Number | None = Field(None, gt=0)


class CrossValidationSummary(BaseModel):
    """Pooled cross-validated figures of the model and of the dwell-time baseline.
    Further keys (per-fold lists, reliability tables) are kept as they are."""

    model_config = ConfigDict(extra="allow", frozen=True)

    auc: Number | None = Field(None, ge=0, le=1)
    accuracy: Number | None = Field(None, ge=0, le=1)
    brier: Number | None = Field(None, ge=0, le=1)
    dwell_auc: Number | None = Field(None, ge=0, le=1)
    dwell_accuracy: Number | None = Field(None, ge=0, le=1)
    dwell_brier: Number | None = Field(None, ge=0, le=1)


class TrainingSummary(BaseModel):
    """How the model was trained: data, labelling, windows and cross-validation."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    recordings: list[str]
    participants: list[str] = Field(default_factory=list)
    n_windows: StrictInt = Field(ge=0)
    n_intent_windows: StrictInt = Field(ge=0)
    n_presses: StrictInt = Field(ge=0)
    stride_samples: StrictInt = Field(ge=1)
    label_rule: str
    cv_groups: Literal["recording", "participant", "none"]
    n_folds: StrictInt = Field(ge=0)
    cv: CrossValidationSummary | None = None
    dwell_threshold_s: Number | None = Field(None, gt=0)
    synthetic_data: bool
    created_utc: str
    warnings: list[str] = Field(default_factory=list)


class IntentModelFile(BaseModel):
    """The JSON schema of a model file (``format`` = :data:`MODEL_FORMAT`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: Literal["gazeguide.intent_model.gnb/1"]
    classes: list[Literal["no_intent", "intent"]] = Field(default_factory=lambda: list(CLASSES))
    features: list[Literal["g1", "g2", "g3"]] = Field(default_factory=lambda: list(FEATURES))
    rate_hz: Number | None = Field(gt=0)
    unit: Literal["px", "deg"]
    theta: list[Row3] = Field(min_length=2, max_length=2)
    var: list[Row3] = Field(min_length=2, max_length=2)
    class_prior: list[Number] = Field(min_length=2, max_length=2)
    metadata: dict[str, Any] = Field(default_factory=dict)
    window_s: Number = Field(DEFAULT_WINDOW_S, gt=0)
    screen: ScreenGeometryRecord | None = None
    training: TrainingSummary | None = None


def _field_name(loc: Sequence[Any]) -> str:
    name = ""
    for part in loc:
        name += f"[{part}]" if isinstance(part, int) else (f".{part}" if name else str(part))
    return name or "<file>"


def _describe(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:5]:
        field = _field_name(err.get("loc", ()))
        if err.get("type") == "missing":
            parts.append(f"field '{field}' is missing")
        elif err.get("type") == "extra_forbidden":
            parts.append(f"field '{field}' is not part of the format")
        else:
            parts.append(f"field '{field}' = {err.get('input')!r}: {err.get('msg')}")
    return "; ".join(parts)


class IntentModel:
    """Gaussian naive Bayes over (G1, G2, G3), two classes (0 = no intent, 1 = intent).

    ``rate_hz`` and ``unit`` ("px" or "deg") record what the model was trained on; G3
    depends on the rate, so :meth:`ensure_compatible` refuses another rate or unit.
    ``metadata`` is free-form JSON data saved with the model; ``metadata["synthetic"]``
    says whether it was fitted to simulated data. ``training`` is the
    :class:`TrainingSummary` written by ``gazeguide intent train``.
    """

    def __init__(
        self,
        *,
        rate_hz: float | None = None,
        unit: str = "px",
        metadata: dict[str, Any] | None = None,
        window_s: float = DEFAULT_WINDOW_S,
        screen: ScreenGeometryRecord | None = None,
        training: TrainingSummary | None = None,
    ) -> None:
        if unit not in UNITS:
            raise IntentModelError(f"unit = {unit!r}: must be one of {UNITS}")
        if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise IntentModelError(f"rate_hz = {rate_hz!r}: must be > 0")
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise IntentModelError(f"window_s = {window_s!r}: must be > 0")
        self.rate_hz = None if rate_hz is None else float(rate_hz)
        self.unit = unit
        self.window_s = float(window_s)
        self.screen = screen
        self.training = training
        self.metadata: dict[str, Any] = dict(metadata or {})
        # per class c in (0, 1): mean[c][f], var[c][f], log prior
        self.theta: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
        self.var: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
        self.prior: tuple[float, float] | None = None
        self._consts: tuple[float, float] | None = None

    @property
    def is_fitted(self) -> bool:
        return self.theta is not None

    @property
    def synthetic(self) -> bool | None:
        """True if fitted to simulated data, False if to recorded data, None if unsaid."""
        value = self.metadata.get("synthetic")
        return value if isinstance(value, bool) else None

    @property
    def cv_auc(self) -> float | None:
        """The cross-validated ROC AUC of the training summary, if any."""
        if self.training is None or self.training.cv is None or self.training.cv.auc is None:
            return None
        return float(self.training.cv.auc)

    def describe(self) -> dict[str, Any]:
        """What a console shows about the model: synthetic, rate, unit, CV AUC, data."""
        t = self.training
        return {
            "synthetic": self.synthetic,
            "rate_hz": self.rate_hz,
            "unit": self.unit,
            "cv_auc": self.cv_auc,
            "cv_groups": None if t is None else t.cv_groups,
            "n_recordings": None if t is None else len(t.recordings),
            "n_participants": None if t is None else len(t.participants),
            "source": self.metadata.get("source"),
        }

    def fit(self, X: Sequence[Sequence[float]] | np.ndarray, y: Sequence[int]) -> IntentModel:
        """Fit with scikit-learn's ``GaussianNB`` (X: n x 3 features, y: 1 = intent)."""
        from sklearn.naive_bayes import GaussianNB  # only needed to fit

        xa = np.asarray(X, dtype=float)
        ya = np.asarray(y).astype(int)
        if xa.ndim != 2 or xa.shape[1] != 3 or xa.shape[0] != ya.shape[0]:
            raise IntentModelError(f"fit: X must be n x 3 and y n long, got {xa.shape}, {ya.shape}")
        if set(np.unique(ya).tolist()) != {0, 1}:
            raise IntentModelError("fit: y must contain both classes 0 (no intent) and 1 (intent)")
        gnb = GaussianNB().fit(xa, ya)
        self._set(gnb.theta_, gnb.var_, gnb.class_prior_)
        self.metadata.setdefault("n_samples", int(xa.shape[0]))
        return self

    def _set(self, theta: Any, var: Any, prior: Any) -> None:
        th = np.asarray(theta, dtype=float)
        va = np.asarray(var, dtype=float)
        pr = np.asarray(prior, dtype=float)
        if th.shape != (2, 3):
            raise IntentModelError(f"field 'theta' (class means) must be 2x3, got {th.shape}")
        if va.shape != (2, 3):
            raise IntentModelError(f"field 'var' (variances) must be 2x3, got {va.shape}")
        if pr.shape != (2,):
            raise IntentModelError(f"field 'class_prior' (priors) must be 2 long, got {pr.shape}")
        for name, arr in (("theta", th), ("var", va), ("class_prior", pr)):
            if not np.all(np.isfinite(arr)):
                raise IntentModelError(f"field '{name}': model parameters must be finite")
        if np.any(va <= 0.0):
            raise IntentModelError("field 'var': model variances must be > 0")
        if np.any(pr <= 0.0) or abs(float(pr.sum()) - 1.0) > 1e-6:
            raise IntentModelError("field 'class_prior': model priors must be > 0 and sum to 1")
        self.theta = (tuple(th[0].tolist()), tuple(th[1].tolist()))  # type: ignore[assignment]
        self.var = (tuple(va[0].tolist()), tuple(va[1].tolist()))  # type: ignore[assignment]
        self.prior = (float(pr[0]), float(pr[1]))
        # log prior - 1/2 sum log(2 pi var), per class
        self._consts = tuple(  # type: ignore[assignment]
            math.log(self.prior[c]) - 0.5 * sum(math.log(2.0 * math.pi * v) for v in self.var[c])
            for c in (0, 1)
        )

    def posterior(self, features: Sequence[float]) -> float:
        """``P(intent | G1, G2, G3)`` in closed form (plain floats)."""
        if self._consts is None or self.theta is None or self.var is None:
            raise IntentModelError("posterior: the model is not fitted")
        g1, g2, g3 = float(features[0]), float(features[1]), float(features[2])
        th0, th1 = self.theta
        v0, v1 = self.var
        j0 = self._consts[0] - 0.5 * (
            (g1 - th0[0]) ** 2 / v0[0] + (g2 - th0[1]) ** 2 / v0[1] + (g3 - th0[2]) ** 2 / v0[2]
        )
        j1 = self._consts[1] - 0.5 * (
            (g1 - th1[0]) ** 2 / v1[0] + (g2 - th1[1]) ** 2 / v1[1] + (g3 - th1[2]) ** 2 / v1[2]
        )
        # p1 = 1 / (1 + exp(j0 - j1)), computed without overflow
        dj = j0 - j1
        if dj >= 0.0:
            e = math.exp(-dj)
            return e / (1.0 + e)
        return 1.0 / (1.0 + math.exp(dj))

    def rate_matches(self, rate_hz: float) -> bool:
        """True if the model records no rate or ``rate_hz`` equals it (relative 1e-6)."""
        return self.rate_hz is None or abs(float(rate_hz) - self.rate_hz) <= 1e-6 * self.rate_hz

    def ensure_compatible(self, rate_hz: float, unit: str, *, resample: bool = False) -> None:
        """Raise :class:`IntentModelError` unless the data's rate and unit match the
        model's (G3 counts samples, so it scales with the rate). ``resample=True``
        accepts another rate: the caller resamples the gaze to :attr:`rate_hz` first."""
        if unit != self.unit:
            raise IntentModelError(
                f"intent model was trained on gaze in {self.unit!r}, the data is in {unit!r}; "
                "retrain in that unit (px, or deg with the screen geometry)"
            )
        if not resample and not self.rate_matches(rate_hz):
            raise IntentModelError(
                f"intent model was trained at {self.rate_hz:g} Hz, the tracker runs at "
                f"{float(rate_hz):g} Hz; G3 depends on the rate: retrain or resample"
            )

    def to_data(self) -> dict[str, Any]:
        """The file's content as plain data (what :meth:`to_json` writes)."""
        if self.theta is None or self.var is None or self.prior is None:
            raise IntentModelError("to_json: the model is not fitted")
        return {
            "format": MODEL_FORMAT,
            "classes": list(CLASSES),
            "features": list(FEATURES),
            "rate_hz": self.rate_hz,
            "unit": self.unit,
            "window_s": self.window_s,
            "theta": [list(self.theta[0]), list(self.theta[1])],
            "var": [list(self.var[0]), list(self.var[1])],
            "class_prior": list(self.prior),
            "metadata": self.metadata,
            "screen": None if self.screen is None else self.screen.model_dump(),
            "training": None if self.training is None else self.training.model_dump(),
        }

    def to_json(self) -> str:
        """Plain-data JSON (never pickled); see :class:`IntentModelFile`."""
        return json.dumps(self.to_data(), indent=2, sort_keys=True, allow_nan=False)

    @classmethod
    def from_json(cls, text: str | bytes) -> IntentModel:
        """Load a model file; anything that is not a valid :class:`IntentModelFile` is
        refused with an :class:`IntentModelError` naming the field."""
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as exc:
            raise IntentModelError(f"intent model: not valid JSON ({exc})") from None
        if not isinstance(data, dict):
            raise IntentModelError("intent model: expected a JSON object")
        if data.get("format") != MODEL_FORMAT:
            raise IntentModelError(
                f"intent model: field 'format' = {data.get('format')!r} is not {MODEL_FORMAT!r}"
            )
        try:
            rec = IntentModelFile.model_validate(data)
        except ValidationError as exc:
            raise IntentModelError(f"intent model: {_describe(exc)}") from None
        if rec.classes != list(CLASSES) or rec.features != list(FEATURES):
            raise IntentModelError(
                f"intent model: fields 'classes'/'features' must be {list(CLASSES)} and "
                f"{list(FEATURES)}, got {rec.classes} and {rec.features}"
            )
        model = cls(
            rate_hz=rec.rate_hz,
            unit=rec.unit,
            metadata=rec.metadata,
            window_s=rec.window_s,
            screen=rec.screen,
            training=rec.training,
        )
        try:
            model._set(rec.theta, rec.var, rec.class_prior)
        except ValueError as exc:
            raise IntentModelError(f"intent model: {exc}") from None
        return model
