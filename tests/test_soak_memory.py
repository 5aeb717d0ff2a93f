"""The soak's memory verdict (bench/soak_lib/soak_memory.py) on made-up RSS series: a process
that keeps growing fails the bound however slowly it started, one that levels off
passes, a flat noisy one passes, and a window too short to tell gives no verdict."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench" / "soak_lib"))

from soak_memory import judge_process, memory_verdict  # noqa: E402


def _series(f, minutes=30, every_s=30):
    return [(t, f(t)) for t in range(0, minutes * 60 + 1, every_s)]


def test_steady_growth_fails_the_bound_and_does_not_level_off():
    # 1.5 MB a minute: the 37-48 MB in 30 minutes the last soaks showed
    v = judge_process(_series(lambda t: 300 + 1.5 * t / 60), bound_mb_per_10min=3.0)
    assert v["growth_mb"] == 45.0
    assert v["last_half_slope_mb_per_10min"] == 15.0
    assert v["levelled_off"] is False and v["within_bound"] is False


def test_growth_that_levels_off_passes():
    # +20 MB in the first 10 minutes, then flat: start-up caches filling, not a leak
    v = judge_process(_series(lambda t: 300 + min(t, 600) / 30), bound_mb_per_10min=3.0)
    assert v["first_half_growth_mb"] == 20.0 and v["second_half_growth_mb"] == 0.0
    assert v["last_half_slope_mb_per_10min"] == 0.0
    assert v["levelled_off"] is True and v["within_bound"] is True


def test_slow_steady_growth_just_over_the_bound_fails():
    v = judge_process(_series(lambda t: 300 + 0.35 * t / 60), bound_mb_per_10min=3.0)
    assert v["last_half_slope_mb_per_10min"] == 3.5 and v["within_bound"] is False


def test_noise_around_a_flat_line_passes():
    wobble = [0.0, 4.0, -3.0, 2.0, -4.0, 3.0]
    pts = [(t, 170 + wobble[i % len(wobble)]) for i, t in enumerate(range(0, 1801, 30))]
    v = judge_process(pts, bound_mb_per_10min=3.0)
    assert v["within_bound"] is True and abs(v["last_half_slope_mb_per_10min"]) < 1.0


def test_a_short_window_gives_no_verdict_and_the_run_is_not_passed():
    short = _series(lambda t: 300.0, minutes=2)
    out = memory_verdict(
        {"console_mb": short, "core_mb": _series(lambda t: 160.0)},
        judged=("console_mb", "core_mb"),
    )
    assert out["per_process"]["console_mb"]["within_bound"] is None
    assert out["per_process"]["core_mb"]["within_bound"] is True
    assert out["bound_met"] is None


def test_one_growing_judged_process_fails_the_run_and_an_unjudged_one_does_not():
    flat = _series(lambda t: 160.0)
    grows = _series(lambda t: 300 + t / 60)
    judged = ("console_mb", "core_mb")
    assert memory_verdict({"console_mb": flat, "core_mb": flat}, judged=judged)["bound_met"]
    assert not memory_verdict({"console_mb": grows, "core_mb": flat}, judged=judged)["bound_met"]
    out = memory_verdict({"console_mb": flat, "core_mb": flat, "browser0_mb": grows}, judged=judged)
    assert out["bound_met"] is True
    assert out["per_process"]["browser0_mb"]["within_bound"] is False  # reported, not judged
