"""Hand-labelled real eye-tracking data for ``bench/gaze_detectors.py``: loading, rates,
the remote-tracker noise condition, and the agreement figures (sample and event level).

Data: ``lookAtPoint_EL`` (IRF, Zemblys et al. 2018, MIT licence; read from ``--data``,
never copied into the repository): EyeLink 1000 at 1000 Hz, six recordings of a
look-at-point task, labelled sample by sample by an expert. ``lookAtPoint_EL_S3`` has only
approximate labels and is left out of all scoring. Screen 53.3 x 30.1 cm, 1920 x 1080 px,
viewing distance 56.5 cm.

Class mapping (the human's six classes onto fixation vs not): ``fixation`` is fixation;
``saccade``, ``pso`` (post-saccadic oscillation), ``blink``, ``pursuit`` and ``undefined``
are not-fixation. Every sample counts, the tracker's lost samples too (a detector's
lost / NaN / unlabelled sample is not-fixation). ``kappa_no_pso`` is the same kappa with
the human's PSO samples left out.

Rates: 1000 Hz as recorded; 500 Hz keeps every 2nd sample with its label and time stamp;
300, 120 and 60 Hz keep the sample nearest each point of an exact 1/rate grid (1000 / rate
is not a whole number there: the intervals are 3-4, 8-9 and 16-17 ms, as a jittered
tracker clock gives). Nothing is filtered or interpolated. ``remote noise``: the 60 Hz
and 120 Hz subsets with the noise of the simulated remote tracker
(:data:`app.gaze.synthetic.REMOTE_60HZ`: per-axis Gaussian, SD 0.3 deg, AR(1) 0.4, a fixed
seed per recording) added to the gaze before it is converted to px; the human's labels
stay as they were.
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sklearn.metrics import cohen_kappa_score

from app.gaze.geometry import ScreenGeometry
from app.gaze.synthetic import REMOTE_60HZ

SCREEN = ScreenGeometry(
    width_px=1920, height_px=1080, width_cm=53.3, height_cm=30.1, distance_cm=56.5
)
SCORED = ("lookAtPoint_EL_S1", "lookAtPoint_EL_S2", "lookAtPoint_EL_S4",
          "lookAtPoint_EL_S5", "lookAtPoint_EL_S6")  # fmt: skip
LEFT_OUT = "lookAtPoint_EL_S3"  # approximate labels only
RATES_HZ = (1000, 500, 300, 120, 60)
REMOTE_RATES_HZ = (120, 60)
#: Recording-wise cross-validation: fold "A" tuned the shipped defaults; fold "B" is the
#: check that the choice does not depend on which recordings tuned it.
FOLDS = {
    "A": {"tune": SCORED[:2], "report": SCORED[2:]},
    "B": {"tune": SCORED[2:], "report": SCORED[:2]},
}


@dataclass(frozen=True, slots=True)
class Trace:
    """One recording as every detector gets it: time (s), gaze (screen px, NaN when lost),
    validity, the screen, the nominal rate, and the human's labels (or the simulation's
    truth mapped to names) with ``scored`` marking the samples that count."""

    name: str
    t_s: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    valid: np.ndarray
    geometry: ScreenGeometry
    rate_hz: float
    human: np.ndarray  # label names
    scored: np.ndarray  # bool


def load(data_dir: Path, name: str) -> Trace:
    path = Path(data_dir) / f"{name}.csv.gz"
    with gzip.open(path, "rt") as fh:
        header = fh.readline().strip().split(",")
        cols = {c: i for i, c in enumerate(header)}
        rows = [line.rstrip("\n").split(",") for line in fh]
    for need in ("t_s", "x_px", "y_px", "valid", "label"):
        if need not in cols:
            raise ValueError(f"{path}: no column {need!r} (header {header})")

    def num(col):
        return np.array([float(r[cols[col]]) if r[cols[col]] else np.nan for r in rows])

    valid = np.array([r[cols["valid"]] == "1" for r in rows])
    x, y = num("x_px"), num("y_px")
    valid &= np.isfinite(x) & np.isfinite(y)
    human = np.array([r[cols["label"]] for r in rows], dtype=object)
    return Trace(name, num("t_s"), x, y, valid, SCREEN, 1000.0, human, np.ones(len(rows), bool))


def at_rate(tr: Trace, rate_hz: int) -> Trace:
    """Keep the samples of a lower rate with their labels (module docstring)."""
    if rate_hz == 1000:
        return tr
    if 1000 % rate_hz == 0:
        keep = np.arange(0, tr.t_s.size, 1000 // rate_hz)
    else:
        keep = np.unique(np.round(np.arange(0, tr.t_s.size - 1, 1000.0 / rate_hz)).astype(int))
    return Trace(f"{tr.name}@{rate_hz}Hz", tr.t_s[keep], tr.x_px[keep], tr.y_px[keep],
                 tr.valid[keep], tr.geometry, float(rate_hz), tr.human[keep],
                 tr.scored[keep])  # fmt: skip


def with_remote_noise(tr: Trace, seed: int) -> Trace:
    """Add the simulated remote tracker's measurement noise (module docstring)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    phi, sd = REMOTE_60HZ.noise_ar, REMOTE_60HZ.noise_deg
    e = lfilter([np.sqrt(1 - phi * phi)], [1, -phi], rng.normal(0, 1, (tr.t_s.size, 2)), axis=0)
    xd, yd = tr.geometry.px_to_deg(tr.x_px, tr.y_px)
    x, y = tr.geometry.deg_to_px(xd + sd * e[:, 0], yd + sd * e[:, 1])
    x = np.where(tr.valid, x, np.nan)
    y = np.where(tr.valid, y, np.nan)
    return Trace(f"{tr.name}+remote-noise", tr.t_s, x, y, tr.valid, tr.geometry, tr.rate_hz,
                 tr.human, tr.scored)  # fmt: skip


def conditions(traces: dict[str, Trace]) -> dict[str, dict[str, Trace]]:
    """condition name -> recording name -> trace, for every rate and the noise condition."""
    out: dict[str, dict[str, Trace]] = {}
    for r in RATES_HZ:
        out[f"{r}Hz"] = {n: at_rate(t, r) for n, t in traces.items()}
    for r in REMOTE_RATES_HZ:
        out[f"{r}Hz+remote-noise"] = {
            n: with_remote_noise(at_rate(t, r), seed=1000 + i)
            for i, (n, t) in enumerate(traces.items())
        }
    return out


# ---- agreement ----------------------------------------------------------------------


def kappa(tr: Trace, is_fix: np.ndarray, *, drop_pso: bool = False) -> float:
    m = tr.scored.copy()
    if drop_pso:
        m &= tr.human != "pso"
    return float(cohen_kappa_score(tr.human[m] == "fixation", np.asarray(is_fix, bool)[m]))


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, last+1) sample indices of each run of True."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def event_figures(tr: Trace, is_fix: np.ndarray) -> dict:
    """Fixation events (runs of fixation samples) against the human's: counts, median
    durations (ms; a run lasts from its first sample to the one after its last), and the
    onset/offset error (ms) of each human fixation to the detected fixation that overlaps
    it most (human fixations with no overlapping detection count as missed)."""
    t_ms = tr.t_s * 1000.0
    period = float(np.median(np.diff(t_ms)))
    end_ms = np.concatenate((t_ms[1:], [t_ms[-1] + period]))
    hs, he = runs(tr.human == "fixation")
    ds, de = runs(np.asarray(is_fix, bool))
    on_err, off_err = [], []
    missed = 0
    j = 0
    for a, b in zip(hs, he, strict=True):
        while j < ds.size and de[j] <= a:
            j += 1
        best, best_ov = -1, 0
        k = j
        while k < ds.size and ds[k] < b:
            ov = min(b, de[k]) - max(a, ds[k])
            if ov > best_ov:
                best, best_ov = k, ov
            k += 1
        if best < 0:
            missed += 1
            continue
        on_err.append(t_ms[ds[best]] - t_ms[a])
        off_err.append(end_ms[de[best] - 1] - end_ms[b - 1])

    def med_dur(s, e):
        return float(np.median(end_ms[e - 1] - t_ms[s])) if s.size else float("nan")

    return {
        "fixations_human": int(hs.size),
        "fixations_detected": int(ds.size),
        "median_duration_human_ms": med_dur(hs, he),
        "median_duration_detected_ms": med_dur(ds, de),
        "human_fixations_missed": missed,
        "onset_error_median_ms": float(np.median(on_err)) if on_err else float("nan"),
        "onset_abs_error_median_ms": float(np.median(np.abs(on_err))) if on_err else float("nan"),
        "offset_error_median_ms": float(np.median(off_err)) if off_err else float("nan"),
        "offset_abs_error_median_ms": (
            float(np.median(np.abs(off_err))) if off_err else float("nan")
        ),
    }


def pooled_events(per_rec: list[dict]) -> dict:
    """Event figures summed (counts) or averaged over recordings (medians: the median of
    the per-recording medians)."""
    out = {}
    for k in per_rec[0]:
        vals = [d[k] for d in per_rec]
        if k.startswith(("fixations_", "human_fixations")):
            out[k] = int(sum(vals))
        else:
            out[k] = round(float(np.nanmedian(vals)), 1)
    return out
