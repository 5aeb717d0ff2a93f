"""The soak's memory verdict: does each process's RSS level off, and is it within a
bound? A helper of ``bench/soak.py``, not a benchmark itself.

``series`` is ``[(t_s, rss_mb), ...]`` per process, sampled through the measured window
(start-up left out). For each process:

- ``growth_mb``: last sample minus first;
- ``first_half_growth_mb`` / ``second_half_growth_mb``: the growth over each half of the
  window (by time, the sample nearest the middle shared);
- ``last_half_slope_mb_per_10min``: least-squares slope over the samples of the second
  half, in MB per 10 minutes (the rate it would go on at);
- ``levelled_off``: the second half grew by at most half of what the first half did, or
  by at most ``noise_mb`` (a flat line);
- ``within_bound``: the last-half slope is at most ``bound_mb_per_10min`` (a process that
  keeps growing at a steady rate fails, however slowly it started).

``bound_met`` is True when every judged process is within the bound; a process with
fewer than 4 samples or under ``min_window_s`` of window cannot be judged (None), and
then ``bound_met`` is None too: a run too short to tell says so instead of passing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

DEFAULT_BOUND_MB_PER_10MIN = 3.0
NOISE_MB = 2.0  # RSS moves by a page-cache-sized step now and then
MIN_WINDOW_S = 240.0


def _slope_mb_per_s(points: Sequence[tuple[float, float]]) -> float:
    t, v = np.asarray(points, dtype=float).T
    if np.ptp(t) <= 0.0:
        return 0.0
    return float(np.polyfit(t, v, 1)[0])  # least squares


def judge_process(
    series: Sequence[tuple[float, float]],
    *,
    bound_mb_per_10min: float = DEFAULT_BOUND_MB_PER_10MIN,
    noise_mb: float = NOISE_MB,
    min_window_s: float = MIN_WINDOW_S,
) -> dict:
    pts = [(float(t), float(v)) for t, v in series if v is not None]
    out: dict = {"samples": len(pts)}
    if len(pts) < 2:
        out["within_bound"] = None
        return out
    t0, t1 = pts[0][0], pts[-1][0]
    mid_t = 0.5 * (t0 + t1)
    mid = min(pts, key=lambda p: abs(p[0] - mid_t))
    first, second = mid[1] - pts[0][1], pts[-1][1] - mid[1]
    out.update(
        start_mb=round(pts[0][1], 1),
        end_mb=round(pts[-1][1], 1),
        max_mb=round(max(v for _, v in pts), 1),
        window_s=round(t1 - t0, 1),
        growth_mb=round(pts[-1][1] - pts[0][1], 1),
        first_half_growth_mb=round(first, 1),
        second_half_growth_mb=round(second, 1),
    )
    last_half = [p for p in pts if p[0] >= mid[0]]
    if len(pts) < 4 or len(last_half) < 2 or t1 - t0 < min_window_s:
        out["last_half_slope_mb_per_10min"] = None
        out["levelled_off"] = out["within_bound"] = None
        return out
    slope = 600.0 * _slope_mb_per_s(last_half)
    out["last_half_slope_mb_per_10min"] = round(slope, 2)
    out["levelled_off"] = second <= max(0.5 * first, noise_mb)
    out["within_bound"] = slope <= bound_mb_per_10min
    return out


def memory_verdict(
    series: dict[str, Sequence[tuple[float, float]]],
    *,
    judged: Sequence[str],
    bound_mb_per_10min: float = DEFAULT_BOUND_MB_PER_10MIN,
    min_window_s: float = MIN_WINDOW_S,
) -> dict:
    """Every process of ``series`` judged; ``bound_met`` over those named in ``judged``."""
    per = {
        name: judge_process(s, bound_mb_per_10min=bound_mb_per_10min, min_window_s=min_window_s)
        for name, s in series.items()
    }
    verdicts = [per[n]["within_bound"] for n in judged if n in per]
    met = None if not verdicts or any(v is None for v in verdicts) else all(verdicts)
    return {
        "bound_mb_per_10min": bound_mb_per_10min,
        "judged": list(judged),
        "per_process": per,
        "bound_met": met,
    }
