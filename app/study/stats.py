"""The paper's statistics (SPEC 8), each through scipy or statsmodels; plain floats out.

- success: Laplace estimate (x + 1) / (n + 2) with a 95 % adjusted-Wald (Agresti-Coull)
  interval (``statsmodels.stats.proportion.proportion_confint``, ``agresti_coull``);
- time: log-transformed; geometric mean exp(mean log t) with the 95 % t interval of the
  mean log time, transformed back (``statsmodels`` ``DescrStatsW.tconfint_mean``);
- attempts: arithmetic mean with a 95 % t interval (the same);
- N-1 chi-square between two proportions (Campbell 2007: Pearson's chi-square without
  continuity correction, from ``scipy.stats.chi2_contingency``, times (N - 1) / N, with
  its p from the chi-square distribution with 1 degree of freedom);
- two-sample t-test (Student's, pooled variance: ``scipy.stats.ttest_ind``).

A statistic that needs more data than there is (an interval from one value, a test with
an empty group) is None, never a made-up number.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as sps
from statsmodels.stats.proportion import proportion_confint
from statsmodels.stats.weightstats import DescrStatsW

ALPHA = 0.05


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % interval (``low``/``high`` None when undefined)."""

    estimate: float | None
    low: float | None
    high: float | None
    n: int

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TestResult:
    statistic: float | None
    p: float | None
    df: float | None
    note: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def _finite(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def laplace_success(successes: int, n: int) -> Interval:
    """Laplace estimate (x+1)/(n+2) and the 95 % Agresti-Coull interval of x out of n."""
    if n <= 0:
        return Interval(None, None, None, 0)
    if not 0 <= successes <= n:
        raise ValueError(f"successes = {successes} not in [0, n = {n}]")
    low, high = proportion_confint(successes, n, alpha=ALPHA, method="agresti_coull")
    return Interval((successes + 1) / (n + 2), _finite(low), _finite(high), n)


def _t_interval(values: Sequence[float]) -> tuple[float | None, float | None, float | None]:
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return None, None, None
    mean = float(x.mean())
    if x.size < 2:
        return mean, None, None
    low, high = DescrStatsW(x).tconfint_mean(alpha=ALPHA)
    return mean, _finite(low), _finite(high)


def geometric_mean_time(times_s: Sequence[float]) -> Interval:
    """Geometric mean of the times (s) with the back-transformed 95 % t interval of the
    mean log time. Times <= 0 have no logarithm: the caller leaves them out (and says)."""
    t = [float(v) for v in times_s]
    if any(not (v > 0.0 and math.isfinite(v)) for v in t):
        raise ValueError("geometric_mean_time: every time must be finite and > 0")
    mean, low, high = _t_interval(np.log(t)) if t else (None, None, None)
    back = lambda v: None if v is None else math.exp(v)  # noqa: E731
    return Interval(back(mean), back(low), back(high), len(t))


def mean_with_t_interval(values: Sequence[float]) -> Interval:
    """Arithmetic mean with its 95 % t interval."""
    mean, low, high = _t_interval(values)
    return Interval(mean, low, high, len(values))


def n_minus_one_chi_square(x1: int, n1: int, x2: int, n2: int) -> TestResult:
    """N-1 chi-square test of two proportions x1/n1 and x2/n2."""
    if n1 <= 0 or n2 <= 0:
        return TestResult(None, None, None, "a group is empty")
    table = np.array([[x1, n1 - x1], [x2, n2 - x2]], dtype=float)
    if (table.sum(axis=0) == 0).any():
        # all successes or all failures in both groups: the proportions are equal and
        # the chi-square is 0 (scipy refuses a table with a zero expected frequency)
        return TestResult(0.0, 1.0, 1.0, "no variation in either group")
    chi2, _, dof, _ = sps.chi2_contingency(table, correction=False)
    n = n1 + n2
    chi2_n1 = float(chi2) * (n - 1) / n
    return TestResult(chi2_n1, float(sps.chi2.sf(chi2_n1, dof)), float(dof))


def two_sample_t_test(a: Sequence[float], b: Sequence[float]) -> TestResult:
    """Student's two-sample t-test (pooled variance) of ``a`` against ``b``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.size < 1 or b.size < 1 or a.size + b.size < 3:
        return TestResult(None, None, None, "too few values (need n1 + n2 >= 3)")
    if np.ptp(np.concatenate([a, b])) == 0.0:
        return TestResult(None, None, None, "all values equal: t is undefined")
    res = sps.ttest_ind(a, b, equal_var=True)
    return TestResult(_finite(res.statistic), _finite(res.pvalue), float(a.size + b.size - 2))


def holm(pvalues: Sequence[float | None]) -> list[float | None]:
    """Holm-adjusted p-values (statsmodels ``multipletests``) of the defined ones."""
    from statsmodels.stats.multitest import multipletests

    idx = [i for i, p in enumerate(pvalues) if p is not None]
    out: list[float | None] = [None] * len(pvalues)
    if idx:
        adj = multipletests([pvalues[i] for i in idx], alpha=ALPHA, method="holm")[1]
        for i, p in zip(idx, adj, strict=True):
            out[i] = float(p)
    return out
