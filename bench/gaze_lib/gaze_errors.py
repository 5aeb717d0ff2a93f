"""Where a detector disagrees with the expert, for ``bench/gaze_detectors.py --errors``.

Every sample where a detector's fixation-vs-not label differs from the expert's is put in
one class, by runs: a run of samples with one expert label that the detector calls
fixation and the expert does not (``FP``), or the other way round (``FN``), classed by the
expert's label and the ones beside the run. The classes, in the order a run is tested:

- ``FP blink/loss``: the run holds a lost sample or is the expert's ``blink`` /
  ``undefined`` (the eyelid's descent and rise, which an EyeLink reports as valid gaze).
- ``FP PSO called fixation``: the expert's post-saccadic oscillation.
- ``FP saccade onset late``: ``saccade``, right after the expert's fixation (the
  saccade's first samples called fixation); ``FP saccade offset early``: ``saccade``
  followed by fixation or PSO; ``FP saccade, other``: a whole saccade.
- ``FN near blink/loss``: within 3 samples of a lost sample or of ``blink`` /
  ``undefined``; ``FN split``: the expert's fixation on both sides (a spurious saccade
  splits a fixation); ``FN short fixation missed``: fixation on neither side (a whole
  fixation missed); ``FN saccade onset early``: the expert's saccade or PSO follows;
  ``FN saccade offset late``: a saccade precedes (no PSO between); ``FN fixation start
  late after PSO``: PSO precedes.

Each class's *kappa cost* is what kappa (fixation vs not, pooled over the recordings) would
gain if the detector agreed with the expert on that class's samples alone. The onset lag
of each expert saccade that starts from a fixation is where the detector's not-fixation
run that holds the expert's onset starts (at most 30 samples before it), or else the first
sample of the saccade the detector calls not-fixation, less the onset (samples; negative:
early).
"""

from __future__ import annotations

import gaze_real
import numpy as np
from sklearn.metrics import cohen_kappa_score

LOSSY = ("blink", "undefined")
NEAR = 3  # samples: an FN run this close to data loss counts as near it
LAG_BACK = 30  # samples: how far before an expert onset a detector's onset is looked for


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, last+1) sample indices of each run of True."""
    d = np.diff(np.concatenate(([0], np.asarray(mask, bool).astype(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _fp_class(label: str, lossy: bool, before: str, after: str) -> str:
    if lossy or label in LOSSY:
        return "FP blink/loss"
    if label == "pso":
        return "FP PSO called fixation"
    if label == "saccade":
        if before == "fixation":
            return "FP saccade onset late"
        if after in ("fixation", "pso"):
            return "FP saccade offset early"
        return "FP saccade, other"
    return f"FP {label}"


def _fn_class(near_loss: bool, before: str, after: str) -> str:
    if near_loss or before in LOSSY or after in LOSSY:
        return "FN near blink/loss"
    if before == "fixation" and after == "fixation":
        return "FN split"
    if before != "fixation" and after != "fixation":
        return "FN short fixation missed"
    if after in ("saccade", "pso"):
        return "FN saccade onset early"
    if before == "saccade":
        return "FN saccade offset late"
    if before == "pso":
        return "FN fixation start late after PSO"
    return "FN other"


def classify(human: np.ndarray, valid: np.ndarray, is_fix: np.ndarray) -> np.ndarray:
    """The class of each sample ("" where the detector agrees with the expert)."""
    human = np.asarray(human, dtype=object)
    is_fix = np.asarray(is_fix, bool)
    n = human.size
    expert_fix = human == "fixation"
    lossy = ~np.asarray(valid, bool) | np.isin(human, LOSSY)
    out = np.full(n, "", dtype=object)
    for kind, mask in (("FP", is_fix & ~expert_fix), ("FN", ~is_fix & expert_fix)):
        # a run: the same kind of disagreement and the same expert label throughout
        change = np.ones(n, bool)
        change[1:] = (mask[1:] != mask[:-1]) | (human[1:] != human[:-1])
        at = np.flatnonzero(change)
        starts = np.flatnonzero(change & mask)
        ends = np.append(at, n)[np.searchsorted(at, starts, side="right")]
        for a, b in zip(starts, ends, strict=True):
            before = human[a - 1] if a > 0 else "start"
            after = human[b] if b < n else "end"
            if kind == "FP":
                out[a:b] = _fp_class(human[a], bool(lossy[a:b].any()), before, after)
            else:
                near = bool(lossy[max(a - NEAR, 0) : b + NEAR].any())
                out[a:b] = _fn_class(near, before, after)
    return out


def onset_lags(human: np.ndarray, is_fix: np.ndarray) -> np.ndarray:
    """Per expert saccade that starts from a fixation: the detector's onset lag (samples;
    module docstring). A saccade the detector never leaves fixation for is left out."""
    human = np.asarray(human, dtype=object)
    not_fix = ~np.asarray(is_fix, bool)
    lags = []
    for a, b in zip(*runs(human == "saccade"), strict=True):
        if a == 0 or human[a - 1] != "fixation":
            continue
        hit = np.flatnonzero(not_fix[a:b])
        if not hit.size:
            continue
        start = a + int(hit[0])
        if start == a:  # not-fixation at the onset already: since when
            while start > 0 and not_fix[start - 1] and a - start < LAG_BACK:
                start -= 1
        lags.append(start - a)
    return np.asarray(lags, dtype=int)


def analysis(traces, masks) -> dict:
    """The classes, their sample counts and kappa costs, and the onset lags, pooled over
    ``traces`` (each with ``human`` and ``valid``) and the detector's fixation ``masks``."""
    human = np.concatenate([t.human for t in traces])
    det = np.concatenate([np.asarray(m, bool) for m in masks])
    expert_fix = human == "fixation"
    pairs = list(zip(traces, masks, strict=True))
    cls = np.concatenate([classify(t.human, t.valid, m) for t, m in pairs])
    k0 = float(cohen_kappa_score(expert_fix, det))
    classes = {}
    for c in sorted(set(cls) - {""}):
        m = cls == c
        fixed = det.copy()
        fixed[m] = expert_fix[m]
        classes[c] = {
            "samples": int(m.sum()),
            "kappa_cost": round(float(cohen_kappa_score(expert_fix, fixed)) - k0, 4),
        }
    lags = np.concatenate([onset_lags(t.human, m) for t, m in pairs])
    return {
        "kappa_pooled": round(k0, 4),
        "disagreements": int((det != expert_fix).sum()),
        "classes": dict(sorted(classes.items(), key=lambda kv: -kv[1]["kappa_cost"])),
        "onset_lag_samples": {
            "saccades": int(lags.size),
            "median": float(np.median(lags)) if lags.size else float("nan"),
            "p10_p90": [float(np.percentile(lags, 10)), float(np.percentile(lags, 90))]
            if lags.size
            else [],
        },
    }


def report(data_dir, recordings, conds, dets) -> dict:
    """:func:`analysis` of each detector (name -> fn(trace) -> fixation mask) on
    ``recordings`` in each condition of :func:`gaze_real.conditions` (all scored recordings
    are loaded so that each gets its usual remote-noise seed; only ``recordings`` are
    run)."""
    if gaze_real.LEFT_OUT in recordings:
        raise ValueError(f"{gaze_real.LEFT_OUT} has approximate labels only: not scored")
    trs = gaze_real.conditions({n: gaze_real.load(data_dir, n) for n in gaze_real.SCORED})
    out = {}
    for c in conds:
        sel = [trs[c][r] for r in recordings]
        out[c] = {d: analysis(sel, [fn(t) for t in sel]) for d, fn in dets.items()}
    return {"recordings": list(recordings), "conditions": out}
