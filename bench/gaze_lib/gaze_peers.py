"""The peers of ``bench/gaze_detectors.py``: each takes a :class:`gaze_real.Trace` (real or
simulated) and returns a boolean "fixation" mask per sample. Lost samples are given to
each peer as NaN / its missing marker. What each variant is, and why, is in
``bench/gaze_detectors.py``'s docstring.
"""

from __future__ import annotations

import contextlib
import io
import warnings

import numpy as np
from gaze_real import Trace

PM_DEFAULTS = {
    "ivt": {"velocity_threshold": 20.0, "minimum_duration": 100},
    "idt": {"dispersion_threshold": 1.0, "minimum_duration": 100},
    "ihmm": {"minimum_duration": 100},
}
PM_GRIDS = {
    # widened until no choice sits on an edge it could move past (session 5: the
    # minimum duration picked its lowest value nearly everywhere, I-DT both ends)
    "ivt": [
        {"velocity_threshold": v, "minimum_duration": d}
        for v in (5, 10, 20, 30, 50, 80, 120, 200)
        for d in (0, 20, 40, 60, 100)
    ],
    "idt": [
        {"dispersion_threshold": v, "minimum_duration": d}
        for v in (0.1, 0.25, 0.5, 1.0, 1.5, 2.5, 4.0)
        for d in (0, 20, 40, 60, 100, 150)
    ],
    "ihmm": [{"minimum_duration": d} for d in (0, 10, 20, 40, 60, 100)],
}


def _deg(tr: Trace) -> np.ndarray:
    x = np.where(tr.valid, tr.x_px, np.nan)
    y = np.where(tr.valid, tr.y_px, np.nan)
    xd, yd = tr.geometry.px_to_deg(x, y)
    return np.column_stack([xd, yd])


def _events_to_mask(t: np.ndarray, onsets, offsets) -> np.ndarray:
    mask = np.zeros(t.size, dtype=bool)
    for a, b in zip(onsets, offsets, strict=True):
        i0, i1 = np.searchsorted(t, a, side="left"), np.searchsorted(t, b, side="right")
        mask[i0:i1] = True
    return mask


def run_pm(tr: Trace, method: str, params: dict) -> np.ndarray:
    import pymovements as pm
    from pymovements.transforms.numpy import pos2vel

    pos = _deg(tr)
    t_ms = np.round((tr.t_s - tr.t_s[0]) * 1000.0).astype(np.int64)
    if method == "idt":
        # pymovements' I-DT refuses irregular timesteps ("interval between timesteps must be
        # constant"); run it on sample indices with the minimum duration in samples
        p = dict(params)
        p["minimum_duration"] = max(1, int(round(p["minimum_duration"] * tr.rate_hz / 1000)))
        ev = pm.events.idt(pos, timesteps=None, **p)
        df = ev.frame
        return _events_to_mask(
            np.arange(t_ms.size), df["onset"].to_numpy(), df["offset"].to_numpy()
        )
    vel = pos2vel(pos, sampling_rate=tr.rate_hz, method="smooth")
    fn = pm.events.ivt if method == "ivt" else pm.events.ihmm
    ev = fn(vel, timesteps=t_ms, **params)
    df = ev.frame
    return _events_to_mask(t_ms, df["onset"].to_numpy(), df["offset"].to_numpy())


def remodnav_settings(rate: float, variant: str) -> tuple[dict, dict]:
    """(classifier, preprocessing) keyword arguments of a remodnav variant at ``rate``."""
    clf_kw: dict = {}
    pre_kw: dict = {}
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
        # at >= 250 Hz every value above equals remodnav's default: say so, run it once
        defaults = {"savgol_length": 0.019, "median_filter_length": 0.05,
                    "min_saccade_duration": 0.01, "min_fixation_duration": 0.04,
                    "max_pso_duration": 0.04, "min_intersaccade_duration": 0.04}  # fmt: skip
        pre_kw = {k: v for k, v in pre_kw.items() if v != defaults[k]}
        clf_kw = {k: v for k, v in clf_kw.items() if k not in defaults or v != defaults[k]}
    return clf_kw, pre_kw


def run_remodnav(tr: Trace, variant: str) -> np.ndarray:
    from remodnav.clf import EyegazeClassifier

    rate = tr.rate_hz
    clf_kw, pre_kw = remodnav_settings(rate, variant)
    data = np.rec.fromarrays(
        [np.where(tr.valid, tr.x_px, np.nan), np.where(tr.valid, tr.y_px, np.nan)],
        names="x,y",
    )
    clf = EyegazeClassifier(px2deg=tr.geometry.deg_per_px_center, sampling_rate=rate, **clf_kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pp = clf.preproc(data, **pre_kw)
        events = clf(pp)
    t_rel = np.arange(tr.t_s.size) / rate  # remodnav assumes regular sampling
    mask = np.zeros(tr.t_s.size, dtype=bool)
    for ev in events:
        if ev["label"] in ("FIXA", "PURS"):
            i0 = np.searchsorted(t_rel, ev["start_time"] - 1e-9, side="left")
            i1 = np.searchsorted(t_rel, ev["end_time"] - 1e-9, side="left")
            mask[i0:i1] = True
    return mask


I2MC_DEFAULT_DOWNSAMPLES = [2, 5, 10]


def i2mc_settings(rate: float, variant: str) -> dict:
    """The options a variant of I2MC changes from its defaults at ``rate``."""
    opt: dict = {}
    if variant == "rate":
        r = int(round(rate))
        ds = [d for d in (2, 3, 5, 10) if r % d == 0][:3]
        if ds != I2MC_DEFAULT_DOWNSAMPLES:
            opt["downsamples"] = ds
        if round(0.2 * rate) < 25:  # the Chebyshev filter needs >= 25 samples per window
            opt["downsampFilter"] = False
    return opt


def run_i2mc(tr: Trace, variant: str) -> np.ndarray:
    import I2MC
    import pandas as pd

    g = tr.geometry
    rate = tr.rate_hz
    miss_x, miss_y = -float(g.width_px), -float(g.height_px)
    df = pd.DataFrame(
        {
            "time": (tr.t_s - tr.t_s[0]) * 1000.0,
            "average_X": np.where(tr.valid, tr.x_px, miss_x),
            "average_Y": np.where(tr.valid, tr.y_px, miss_y),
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
    opt.update(i2mc_settings(rate, variant))
    # I2MC's k-means++ draws from numpy's global generator; seeded so a run repeats
    np.random.seed(0)
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fix, _, _ = I2MC.I2MC(df, opt, logging=False)
    mask = np.zeros(tr.t_s.size, dtype=bool)
    if fix:
        for a, b in zip(fix["start"], fix["end"], strict=True):
            mask[int(a) : int(b) + 1] = True
    return mask


def tune_pm(traces: list[Trace], score, methods=("ivt", "idt", "ihmm")) -> dict[str, dict]:
    """Best pymovements parameters of each of ``methods`` on ``traces`` (mean ``score``)."""
    out = {}
    for m in methods:
        grid = PM_GRIDS[m]
        scores = []
        for params in grid:
            try:
                scores.append(np.mean([score(tr, run_pm(tr, m, params)) for tr in traces]))
            except Exception:  # a setting the detector refuses scores nothing
                scores.append(-np.inf)
        out[m] = grid[int(np.argmax(scores))]
    return out


def same_as(name: str, rate: float, pm_tuned: dict[str, dict]) -> str | None:
    """The variant whose settings ``name`` repeats at ``rate`` (its result is reused), or
    None."""
    if name == "remodnav/rate" and remodnav_settings(rate, "rate") == ({}, {}):
        return "remodnav/default"
    if name == "i2mc/rate" and not i2mc_settings(rate, "rate"):
        return "i2mc/default"
    for m in ("ivt", "idt", "ihmm"):
        if name == f"pm-{m}/tuned" and pm_tuned.get(m) == PM_DEFAULTS[m]:
            return f"pm-{m}/default"
    return None


def peers(pm_tuned: dict[str, dict]):
    """name -> fn(trace) for every peer variant; ``pm_tuned`` maps method -> params."""
    out = {}
    for m in ("ivt", "idt", "ihmm"):
        out[f"pm-{m}/default"] = lambda tr, m=m: run_pm(tr, m, PM_DEFAULTS[m])
        out[f"pm-{m}/tuned"] = lambda tr, m=m: run_pm(tr, m, pm_tuned[m])
    for v in ("default", "rate"):
        out[f"remodnav/{v}"] = lambda tr, v=v: run_remodnav(tr, v)
        out[f"i2mc/{v}"] = lambda tr, v=v: run_i2mc(tr, v)
    return out
