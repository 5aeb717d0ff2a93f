"""Our filter's speed for ``bench/gaze_detectors.py`` (``ours_throughput``): batch labelling
and the online ``push()``, one core. Timings depend on machine load; say under what load
they were measured."""

from __future__ import annotations

import time

import numpy as np

from app.gaze.fixation import FixationFilter, filter_recording
from app.gaze.synthetic import LAB_500HZ, generate_recording


def throughput() -> dict:
    """Our filter's speed: batch labelling of a 1,000,000-sample recording (best of 3) and
    the online push() per sample (median and p99 over 50,000 samples), one core."""
    rec = generate_recording(LAB_500HZ, duration_s=2000.0, seed=999)
    n = rec.t_s.size
    best, best_cpu = np.inf, np.inf
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        filter_recording(rec.t_s, rec.x_px, rec.y_px, rec.valid, geometry=rec.geometry)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    f = FixationFilter(geometry=rec.geometry)
    m = 50_000
    ts, xs, ys, vs = (a[:m].tolist() for a in (rec.t_s, rec.x_px, rec.y_px, rec.valid))
    dts = np.empty(m)
    clock = time.perf_counter_ns
    for i in range(m):
        t0 = clock()
        f.push(ts[i], xs[i], ys[i], vs[i])
        dts[i] = clock() - t0
    return {
        "batch_samples": int(n),
        "batch_samples_per_s": round(n / best),
        "batch_samples_per_cpu_s": round(n / max(best_cpu, 1e-9)),
        "push_median_us": round(float(np.median(dts)) / 1000.0, 2),
        "push_p99_us": round(float(np.percentile(dts, 99)) / 1000.0, 2),
    }
