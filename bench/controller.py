"""Benchmark of the controller core: the 1 kHz assist step and the per-sample gaze update.

    .venv/bin/python bench/controller.py [--json] [--n 20000]

Figures (microseconds per call, wall clock, ``time.perf_counter_ns``):

- ``step_boundary_*_us``: ``AssistController.step`` in boundary mode with intent adjustment,
  the stylus circling through the funnel wall (in and out of contact) while the confidence
  changes, so the proxy, the rate limiters and the adjustment all work;
- ``step_guidance_*_us``: the same in guidance mode;
- ``gaze_update_{60,120}hz_*_us``: ``IntentTracker.push`` on a full 2 s window (features over
  the window + closed-form posterior), the per-sample gaze path;
- ``gaze_features_posterior_120hz_median_us``: the public numpy ``gaze_features`` plus
  ``IntentModel.posterior`` on the same window, for comparison;
- ``sklearn_predict_proba_median_us``: scikit-learn's ``predict_proba`` on one sample, for
  scale (it must not sit on the per-sample path).

Targets on the 2-core dev machine: step median <= 20 us, p99 <= 60 us; gaze update median
<= 40 us. Timings depend on machine load; the JSON says how many CPUs there were.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import sys
import time

import numpy as np

from app.config.controller import ControllerConfig
from app.controller.assist import AssistController, AssistInput
from app.controller.intent import IntentModel, IntentTracker, gaze_features


def _stats(ns: list[int], prefix: str) -> dict[str, float]:
    a = np.asarray(ns, dtype=float) / 1000.0
    return {
        f"{prefix}_median_us": round(float(np.median(a)), 3),
        f"{prefix}_p99_us": round(float(np.percentile(a, 99)), 3),
        f"{prefix}_max_us": round(float(a.max()), 3),
    }


def bench_step(mode: str, n: int) -> dict[str, float]:
    cfg = ControllerConfig()
    ctl = AssistController(cfg.assist_settings("grasping"))
    ws = ctl.settings.workspace
    target = (0.45, 0.0, 0.12)
    # a circle of radius 4 cm (world) at 2 cm above the target: crosses the funnel wall
    path = []
    for i in range(1000):
        a = 2.0 * math.pi * i / 1000.0
        p_world = (0.45 + 0.04 * math.cos(a), 0.04 * math.sin(a), 0.14)
        path.append(ws.world_to_device(p_world))
    vel = (0.0, 0.0, 0.0)
    inputs = [
        AssistInput(path[i % 1000], vel, target, 0.5 + 0.5 * math.sin(i / 700.0), mode, True, 1e-3)
        for i in range(n)
    ]
    for inp in inputs[:3000]:  # warm up: H ramps, contact starts
        ctl.step(inp)
    out: list[int] = []
    step = ctl.step
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for inp in inputs:
            t0 = clock()
            step(inp)
            out.append(clock() - t0)
    finally:
        gc.enable()
    res = _stats(out, f"step_{mode}")
    # untimed replay: how much of the run was in contact / under guidance force
    busy = sum(
        1
        for inp in inputs
        if (o := ctl.step(inp)).penetration_m > 0 or any(o.guidance_force_world_n)
    )
    res[f"step_{mode}_active_fraction"] = round(busy / len(inputs), 3)
    return res


def _model(rate_hz: float) -> IntentModel:
    rng = np.random.default_rng(0)
    n = round(2.0 * rate_hz)
    X, y = [], []
    for _ in range(40):
        s = rng.uniform(1.0, 6.0)
        X.append(gaze_features(s * rng.standard_normal(n), s * rng.standard_normal(n)))
        y.append(1)
        X.append(gaze_features(rng.uniform(0, 1500, n), rng.uniform(0, 1000, n)))
        y.append(0)
    return IntentModel(rate_hz=rate_hz, metadata={"synthetic": True}).fit(X, y)


def bench_gaze(rate_hz: float, n: int) -> tuple[dict[str, float], IntentModel]:
    model = _model(rate_hz)
    tr = IntentTracker(model, rate_hz=rate_hz)
    rng = np.random.default_rng(1)
    xs = (800 + rng.normal(0, 5, n + 1000)).tolist()
    ys = (500 + rng.normal(0, 5, n + 1000)).tolist()
    for i in range(1000):
        tr.push(i / rate_hz, xs[i], ys[i], True)
    out: list[int] = []
    clock = time.perf_counter_ns
    push = tr.push
    gc.disable()
    try:
        for i in range(1000, 1000 + n):
            t0 = clock()
            push(i / rate_hz, xs[i], ys[i], True)
            out.append(clock() - t0)
    finally:
        gc.enable()
    return _stats(out, f"gaze_update_{int(rate_hz)}hz"), model


def bench_public_features(model: IntentModel, rate_hz: float, n: int) -> float:
    w = round(2.0 * rate_hz)
    rng = np.random.default_rng(2)
    x = 800 + rng.normal(0, 5, w)
    y = 500 + rng.normal(0, 5, w)
    out = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        model.posterior(gaze_features(x, y))
        out.append(time.perf_counter_ns() - t0)
    return round(float(np.median(out)) / 1000.0, 3)


def bench_sklearn(n: int) -> float:
    from sklearn.naive_bayes import GaussianNB

    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 3))
    y = (X[:, 0] > 0).astype(int)
    gnb = GaussianNB().fit(X, y)
    x = X[:1]
    out = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        gnb.predict_proba(x)
        out.append(time.perf_counter_ns() - t0)
    return round(float(np.median(out)) / 1000.0, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--n", type=int, default=20000, help="calls per figure (default 20000)")
    args = ap.parse_args(argv)
    n = max(1000, args.n)
    res: dict[str, object] = {
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "loadavg_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "n_calls": n,
    }
    res.update(bench_step("boundary", n))
    res.update(bench_step("guidance", n))
    for rate in (60.0, 120.0):
        stats, model = bench_gaze(rate, n)
        res.update(stats)
    res["gaze_features_posterior_120hz_median_us"] = bench_public_features(model, 120.0, 2000)
    res["sklearn_predict_proba_median_us"] = bench_sklearn(2000)
    res["targets"] = {
        "step_median_us": 20.0,
        "step_p99_us": 60.0,
        "gaze_update_median_us": 40.0,
    }
    res["meets_targets"] = bool(
        res["step_boundary_median_us"] <= 20.0
        and res["step_boundary_p99_us"] <= 60.0
        and res["gaze_update_60hz_median_us"] <= 40.0
        and res["gaze_update_120hz_median_us"] <= 40.0
    )
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:45s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
