"""Intent confidence from gaze, SPEC section 3.

Features over a segment of gaze samples (screen px of the operator's screen, or deg):
the points are smoothed with a 5-point moving average ('valid' mode: n points give
n - 4), then with ``m`` the mean of the smoothed points

- G1 = max distance of the smoothed points to ``m``,
- G2 = mean distance of the smoothed points to ``m``,
- G3 = number (an int) of smoothed points strictly closer to ``m`` than G2.

A Gaussian naive Bayes model over (G1, G2, G3) gives ``p_i = P(intent | G)``; it is
fitted with scikit-learn but evaluated in closed form (no scikit-learn at predict time)
and saved as plain JSON. Confidence ``ci = 0`` if ``p_i < 0.5`` else ``2 (p_i - 0.5)``.

:class:`IntentTracker` keeps the last ``round(window_s * rate_hz)`` valid samples in a
preallocated ring and recomputes the features per sample in a few vectorised calls.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.controller.intent_model import MODEL_FORMAT, UNITS, IntentModel, IntentModelError

__all__ = [
    "MODEL_FORMAT",
    "UNITS",
    "IntentEstimate",
    "IntentModel",
    "IntentModelError",
    "IntentTracker",
    "confidence_from_posterior",
    "gaze_features",
]


def gaze_features(x_px: Sequence[float], y_px: Sequence[float]) -> tuple[float, float, int]:
    """(G1, G2, G3) of raw gaze samples (px or deg); smooths them itself.

    Raises ``ValueError`` on fewer than 5 points, unequal lengths or non-finite values.
    """
    x = np.asarray(x_px, dtype=float)
    y = np.asarray(y_px, dtype=float)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(f"x and y must be 1-D and equally long, got {x.shape} and {y.shape}")
    if x.size < 5:
        raise ValueError(f"gaze_features needs at least 5 samples, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("gaze_features: samples must be finite (drop invalid ones first)")
    k = np.full(5, 0.2)
    sx = np.convolve(x, k, mode="valid")
    sy = np.convolve(y, k, mode="valid")
    dist = np.hypot(sx - sx.mean(), sy - sy.mean())
    g2 = float(dist.mean())
    return float(dist.max()), g2, int(np.count_nonzero(dist < g2))


def confidence_from_posterior(p: float) -> float:
    """``ci = 0`` if ``p < 0.5`` else ``2 (p - 0.5)``; ``p`` must be in [0, 1]."""
    p = float(p)
    if not (0.0 <= p <= 1.0):
        raise ValueError(f"posterior p = {p!r}: must be in [0, 1]")
    return 0.0 if p < 0.5 else 2.0 * (p - 0.5)


@dataclass(frozen=True, slots=True)
class IntentEstimate:
    """Result of one gaze sample: posterior, confidence ci (0 when not enough samples
    or tracking lost), the features when computed, and whether tracking is lost."""

    p_intent: float
    confidence: float
    features: tuple[float, float, int] | None
    tracking_lost: bool


class TrackingLoss:
    """SPEC 3's tracking-loss rule, the one implementation of it: the eyes count as lost
    when no valid sample came for more than ``limit_s`` (0.75 s), or none ever came,
    until the next valid sample. :class:`IntentTracker` applies it per sample; a caller
    without samples (a tracker that went silent) asks :meth:`lost_at` with its clock."""

    __slots__ = ("limit_s", "last_valid_t_s")

    def __init__(self, limit_s: float = 0.75) -> None:
        if not (math.isfinite(limit_s) and limit_s > 0.0):
            raise ValueError(f"tracking_loss_s = {limit_s!r}: must be > 0")
        self.limit_s = float(limit_s)
        self.last_valid_t_s: float | None = None

    def reset(self) -> None:
        self.last_valid_t_s = None

    def valid_at(self, t_s: float) -> None:
        """A valid sample at ``t_s``: tracked again."""
        self.last_valid_t_s = t_s

    def lost_at(self, t_s: float) -> bool:
        """True when untracked for more than ``limit_s`` at ``t_s`` (NaN counts as lost)."""
        last = self.last_valid_t_s
        return last is None or not (t_s - last <= self.limit_s)


_NO_ESTIMATE = IntentEstimate(0.0, 0.0, None, False)  # tracked, window not yet full
_LOST = IntentEstimate(0.0, 0.0, None, True)  # untracked for longer than the loss limit


class IntentTracker:
    """Online intent confidence over the last ``round(window_s * rate_hz)`` valid samples.

    This is the one place the SPEC 3 tracking-loss rule lives (the gaze path and the
    runtime read ``tracking_lost`` from here). Invalid samples are skipped (not
    counted), so a blink does not shorten the segment, and while the loss lasts at most
    ``tracking_loss_s`` the estimate stays where the last valid segment put it. Eyes not
    tracked for more than ``tracking_loss_s`` (or never tracked): confidence 0 until
    tracking returns. Fewer valid samples than the window since tracking began:
    confidence 0. With ``restart_after_loss`` the window also refills from scratch
    after such a loss (off by default: SPEC 3 only zeroes ``ci`` while lost).

    With ``model=None`` the tracker computes the features only (``p_intent`` and the
    confidence stay 0): training and evaluation (:mod:`app.intent`) replay recordings
    through it, so their windows are built exactly as the runtime builds them.
    """

    __slots__ = (
        "model",
        "rate_hz",
        "window_s",
        "tracking_loss_s",
        "restart_after_loss",
        "n",
        "_sx",
        "_sy",
        "_rx",
        "_ry",
        "_count",
        "_nraw",
        "_head",
        "loss",
        "_lost",
        "_k",
        "_last",
    )

    def __init__(
        self,
        model: IntentModel | None,
        *,
        rate_hz: float,
        window_s: float = 2.0,
        tracking_loss_s: float = 0.75,
        unit: str | None = None,
        restart_after_loss: bool = False,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz = {rate_hz!r}: must be > 0")
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"window_s = {window_s!r}: must be > 0")
        if model is not None:
            if not model.is_fitted:
                raise IntentModelError("IntentTracker needs a fitted IntentModel")
            model.ensure_compatible(rate_hz, unit if unit is not None else model.unit)
        n = round(window_s * rate_hz)
        if n < 5:
            raise ValueError(f"window of {n} samples (window_s * rate_hz) is shorter than 5")
        self.model = model
        self.rate_hz = float(rate_hz)
        self.window_s = float(window_s)
        self.tracking_loss_s = float(tracking_loss_s)
        self.loss = TrackingLoss(tracking_loss_s)  # raises on a bad limit
        self.restart_after_loss = bool(restart_after_loss)
        self.n = n
        self._k = n - 4  # smoothed points in a full window
        # Doubled rings: each value is written at i and i + k, so the last k values are
        # always the contiguous slice [head, head + k) -- a view, no copy.
        self._sx = np.zeros(2 * self._k)
        self._sy = np.zeros(2 * self._k)
        self._rx = [0.0] * 5  # last 5 raw valid samples, for the moving average
        self._ry = [0.0] * 5
        self.reset()

    def reset(self) -> None:
        """Forget all samples (confidence 0 until a full window has been seen again)."""
        self._count = 0  # valid samples since tracking began (capped at n)
        self._nraw = 0  # same, uncapped: indexes the 5-sample raw ring
        self._head = 0
        self.loss.reset()
        self._lost = False
        self._last = _NO_ESTIMATE  # what the last valid sample gave (kept over a blink)

    @property
    def valid_count(self) -> int:
        return self._count

    def push(self, t_s: float, x_px: float, y_px: float, valid: bool) -> IntentEstimate:
        """Add one sample (time s, screen px or deg) and return the estimate."""
        if valid and not (math.isfinite(x_px) and math.isfinite(y_px)):
            valid = False
        if not valid:
            if self.loss.lost_at(t_s):
                if not self._lost and self.restart_after_loss and self._count:
                    self._count = 0
                    self._nraw = 0
                self._lost = True
                return _LOST
            return self._last  # a blink: skipped, ci stays where the last segment put it
        self.loss.valid_at(t_s)
        self._lost = False
        c = self._nraw
        i5 = c % 5
        self._rx[i5] = x_px
        self._ry[i5] = y_px
        c += 1
        self._nraw = c
        if c >= 5:
            rx = self._rx
            ry = self._ry
            # Same summation order as np.convolve's valid window, oldest first.
            j = c % 5
            mx = (
                rx[j] * 0.2 + rx[(j + 1) % 5] * 0.2 + rx[(j + 2) % 5] * 0.2
                + rx[(j + 3) % 5] * 0.2 + rx[(j + 4) % 5] * 0.2
            )  # fmt: skip
            my = (
                ry[j] * 0.2 + ry[(j + 1) % 5] * 0.2 + ry[(j + 2) % 5] * 0.2
                + ry[(j + 3) % 5] * 0.2 + ry[(j + 4) % 5] * 0.2
            )  # fmt: skip
            k = self._k
            h = self._head
            self._sx[h] = mx
            self._sx[h + k] = mx
            self._sy[h] = my
            self._sy[h + k] = my
            self._head = h + 1 if h + 1 < k else 0
        if c > self.n:
            c = self.n
        self._count = c
        if c < self.n:
            self._last = _NO_ESTIMATE
            return _NO_ESTIMATE
        h = self._head
        k = self._k
        sx = self._sx[h : h + k]
        sy = self._sy[h : h + k]
        dist = np.hypot(sx - sx.mean(), sy - sy.mean())
        g2 = float(dist.mean())
        feats = (float(dist.max()), g2, int(np.count_nonzero(dist < g2)))
        if self.model is None:
            est = IntentEstimate(0.0, 0.0, feats, False)
        else:
            p = self.model.posterior(feats)
            est = IntentEstimate(p, 0.0 if p < 0.5 else 2.0 * (p - 0.5), feats, False)
        self._last = est
        return est
