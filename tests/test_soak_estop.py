"""The soak's e-stop summary (bench/soak_lib/soak_estop.py)."""

from __future__ import annotations

import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH / "soak_lib"))
sys.path.insert(0, str(BENCH / "estop_lib"))  # soak_estop reads the force as bench/estop.py does

from soak_estop import latency_summary  # noqa: E402


def test_summary_gives_percentiles_counts_and_every_sample():
    samples = [(float(i), float(ms), 1.0) for i, ms in enumerate([5, 7, 9, 11, 300])]
    s = latency_summary(samples, timeouts=1, skipped=2)
    assert (s["samples"], s["timeouts"], s["skipped"]) == (5, 1, 2)
    assert s["p50_ms"] == 9.0 and s["max_ms"] == 300.0
    assert 11.0 < s["p99_ms"] < 300.0  # between the worst two: numpy's linear percentile
    assert s["samples_t_s_ms_answer_ms"][-1] == [4.0, 300.0, 1.0]
    assert s["answer_p50_ms"] == 1.0


def test_no_sample_has_no_percentiles():
    s = latency_summary([], timeouts=3, skipped=0)
    assert s == {"samples": 0, "timeouts": 3, "skipped": 0}
