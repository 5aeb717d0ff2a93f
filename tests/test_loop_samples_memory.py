"""The core loop's period and publishing samples (FirstSamples): the buffer is allocated
and touched up front, so the process's memory does not grow while a long run fills it
(the soak saw the core grow ~2 MB per 10 minutes as 3 x 600k samples came in), and it
keeps the first ``capacity`` samples of the window."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.runtime.clock import FirstSamples


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    pytest.skip("no /proc/self/status here")


def test_filling_the_buffer_does_not_grow_the_process():
    n = 2_000_000  # 16 MB of samples: far above the noise of a Python process's RSS
    samples = FirstSamples(n)
    before = _rss_mb()
    for i in range(n):
        samples.append(i * 1e-3)
    grown = _rss_mb() - before
    assert len(samples) == n
    assert grown < 4.0, f"RSS grew {grown:.1f} MB while filling a preallocated buffer"


def test_keeps_the_first_samples_and_clears_for_a_new_window():
    s = FirstSamples(3)
    assert not s and len(s.values()) == 0
    for v in (0.001, 0.002, 0.003, 0.004):
        s.append(v)
    assert len(s) == 3
    assert np.frombuffer(s.values(), dtype=np.float64).tolist() == [0.001, 0.002, 0.003]
    assert np.frombuffer(s.tobytes(), dtype=np.float64).tolist() == [0.001, 0.002, 0.003]
    s.clear()
    s.append(0.5)
    assert np.frombuffer(s.values(), dtype=np.float64).tolist() == [0.5]
    with pytest.raises(ValueError):
        FirstSamples(0)
