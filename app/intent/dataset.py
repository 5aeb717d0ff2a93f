"""Labels and windows of collection recordings, as the paper labels them and the
runtime builds them.

Labelling (SPEC 3): the ``round(window_s x rate)`` valid samples up to and including the
row nearest each press are ``intent``; everything else is ``no intent``.

Windows: the recording is replayed sample by sample through the runtime's own
:class:`app.controller.intent.IntentTracker` (without a model it yields the features
only) and the runtime's :class:`app.gaze.fixation.FixationFilter`, with px turned into
degrees by :meth:`app.gaze.geometry.ScreenGeometry.px_to_deg` when the unit is deg, just
as :class:`app.runtime.real_adapters.RealGazePipeline` does. Every ``stride``-th sample
with a full window gives one row: the features (G1, G2, G3), the dwell time of the
current fixation (for the dwell baseline) and the label of the window's last sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.config.controller import IntentSettings
from app.controller.intent import IntentTracker
from app.gaze.config import GazeConfig
from app.gaze.fixation import FixationFilter
from app.gaze.geometry import ScreenGeometry
from app.intent.recording import Recording, RecordingError

WINDOW_S = IntentSettings().window_s  # SPEC 3: the segment is round(2 s x rate) valid samples
DEFAULT_STRIDE = 3
LABEL_RULE = (
    "the round(2 s x rate) valid samples up to the row nearest each press are intent, all "
    "else no intent; a window takes the label of its last sample"
)


def intent_labels(rec: Recording, *, window_s: float = WINDOW_S) -> np.ndarray:
    """Per-sample labels (True = intent) by the paper's rule."""
    n = round(window_s * rec.rate_hz)
    labels = np.zeros(len(rec.t_s), bool)
    valid_idx = np.flatnonzero(rec.valid)
    for k in rec.press_indices:
        before = valid_idx[valid_idx <= k]
        labels[before[-n:]] = True
    return labels


def labelling_warnings(
    rec: Recording, *, window_s: float = WINDOW_S, max_untracked_s: float = 0.75
) -> list[str]:
    """What makes the paper's rule doubtful on this recording (the recording still
    trains): presses with less than a full window before them, presses closer together
    than the window, and stretches without valid gaze longer than ``max_untracked_s``.
    A recording without presses is an error (:class:`RecordingError`)."""
    presses = rec.press_indices
    if presses.size == 0:
        raise RecordingError(
            f"{rec.name}: no presses (no row has key = space): nothing to label as intent"
        )
    n = round(window_s * rec.rate_hz)
    out: list[str] = []
    valid_idx = np.flatnonzero(rec.valid)
    t = rec.t_s
    for k in presses:
        have = int(np.count_nonzero(valid_idx <= k))
        if have < n:
            out.append(
                f"{rec.name}: press at t = {t[k]:.3f} s (line {k + 2}) has {have} valid samples "
                f"before it, fewer than the {n} of a {window_s:g} s window (a press within "
                "the first 2 s): its intent label is short"
            )
    for a, b in zip(presses[:-1], presses[1:], strict=True):
        if t[b] - t[a] < window_s:
            out.append(
                f"{rec.name}: presses at t = {t[a]:.3f} s and {t[b]:.3f} s (lines {a + 2}, "
                f"{b + 2}) are {t[b] - t[a]:.3f} s apart, less than {window_s:g} s: their "
                "intent windows overlap"
            )
    # stretches without valid gaze: from the last valid sample to the next one
    if valid_idx.size == 0:
        raise RecordingError(f"{rec.name}: no valid gaze sample at all")
    edges = np.r_[t[0], t[valid_idx], t[-1]]
    gaps = np.diff(edges)
    for g in np.flatnonzero(gaps > max_untracked_s):
        out.append(
            f"{rec.name}: {gaps[g]:.3f} s without valid gaze from t = {edges[g]:.3f} s to "
            f"{edges[g + 1]:.3f} s (longer than {max_untracked_s:g} s: tracking lost)"
        )
    return out


def recording_geometry(rec: Recording) -> ScreenGeometry | None:
    """The recording's screen as a :class:`ScreenGeometry`, if its size in cm and the
    viewing distance are known."""
    s = None if rec.sidecar is None else rec.sidecar.screen
    if s is None or s.width_cm is None or s.height_cm is None or s.distance_cm is None:
        return None
    return ScreenGeometry(
        width_px=s.width_px,
        height_px=s.height_px,
        width_cm=float(s.width_cm),
        height_cm=float(s.height_cm),
        distance_cm=float(s.distance_cm),
    )


@dataclass(frozen=True, eq=False)
class Windows:
    """One row per window: features, label, dwell time and the time of the last sample."""

    recording: str
    group: str
    X: np.ndarray  # (m, 3): G1, G2 (px or deg), G3
    y: np.ndarray  # (m,) int: 1 = intent
    dwell_s: np.ndarray  # (m,) duration of the current fixation (0 if not fixating)
    t_s: np.ndarray  # (m,)


def recording_windows(
    rec: Recording,
    *,
    unit: str = "px",
    stride: int = DEFAULT_STRIDE,
    gaze_config: GazeConfig | None = None,
    intent_settings: IntentSettings | None = None,
    group: str | None = None,
) -> Windows:
    """Replay ``rec`` through the runtime's tracker and fixation filter (see the module
    docstring) with the runtime's settings: ``gaze_config`` (the fixation filter) and
    ``intent_settings`` (``controller.intent``: window, tracking-loss rule); ``unit``
    'deg' needs the screen geometry in the sidecar."""
    if stride < 1:
        raise ValueError(f"stride = {stride!r}: must be >= 1")
    cfg = gaze_config if gaze_config is not None else GazeConfig()
    geometry = recording_geometry(rec)
    if unit == "deg" and geometry is None:
        raise RecordingError(
            f"{rec.name}: unit deg needs the screen size in cm and the viewing distance in the "
            "sidecar (screen.width_cm, screen.height_cm, screen.distance_cm)"
        )
    s = intent_settings if intent_settings is not None else IntentSettings()
    tracker = IntentTracker(
        None,
        rate_hz=rec.rate_hz,
        window_s=s.window_s,
        tracking_loss_s=s.tracking_loss_s,
        restart_after_loss=s.restart_after_loss,
    )
    fixation = FixationFilter(cfg.fixation.to_config(), geometry=geometry)
    labels = intent_labels(rec, window_s=s.window_s)
    X, y, dwell, ts = [], [], [], []
    full = 0
    t, xs, ys, valid = rec.t_s, rec.x_px, rec.y_px, rec.valid
    for i in range(len(t)):
        ok = bool(valid[i])
        fe = fixation.push(float(t[i]), float(xs[i]), float(ys[i]), ok)
        if unit == "deg" and ok:
            x, yv = geometry.px_to_deg(xs[i], ys[i])  # type: ignore[union-attr]
        else:
            x, yv = float(xs[i]), float(ys[i])
        est = tracker.push(float(t[i]), x, yv, ok)
        if not ok or est.features is None:  # a window ends on a valid sample only
            continue
        if full % stride == 0:
            X.append(est.features)
            y.append(int(labels[i]))
            dur = fe.duration_s if fe.fixating and math.isfinite(fe.duration_s) else 0.0
            dwell.append(dur)
            ts.append(float(t[i]))
        full += 1
    return Windows(
        recording=rec.name,
        group=group if group is not None else rec.name,
        X=np.asarray(X, float).reshape(-1, 3),
        y=np.asarray(y, int),
        dwell_s=np.asarray(dwell, float),
        t_s=np.asarray(ts, float),
    )


def resample_recording(rec: Recording, rate_hz: float) -> Recording:
    """``rec`` on a uniform grid at ``rate_hz`` (linear interpolation between valid
    neighbours; a new sample is valid only when both neighbours are valid and less than
    two old sample periods apart); each press goes to the new row nearest it."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz = {rate_hz!r}: must be > 0")
    t_new = np.arange(rec.t_s[0], rec.t_s[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
    t_new = t_new[t_new <= rec.t_s[-1]]
    j = np.clip(np.searchsorted(rec.t_s, t_new, side="right"), 1, len(rec.t_s) - 1)
    i0, i1 = j - 1, j
    t0, t1 = rec.t_s[i0], rec.t_s[i1]
    w = np.where(t1 > t0, (t_new - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
    ok = rec.valid[i0] & rec.valid[i1] & ((t1 - t0) < 2.0 / rec.rate_hz)
    x = np.where(ok, rec.x_px[i0] * (1 - w) + rec.x_px[i1] * w, np.nan)
    y = np.where(ok, rec.y_px[i0] * (1 - w) + rec.y_px[i1] * w, np.nan)
    press = np.zeros(len(t_new), bool)
    for k in rec.press_indices:
        press[int(np.argmin(np.abs(t_new - rec.t_s[k])))] = True
    side = None if rec.sidecar is None else rec.sidecar.model_copy(update={"rate_hz": rate_hz})
    return Recording(
        name=rec.name,
        t_s=t_new,
        x_px=x,
        y_px=y,
        valid=ok,
        press=press,
        rate_hz=float(rate_hz),
        sidecar=side,
        warnings=rec.warnings
        + (f"{rec.name}: resampled from {rec.rate_hz:g} Hz to {rate_hz:g} Hz",),
    )
