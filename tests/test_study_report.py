"""The study report's figures against an independent computation (closed forms, tabled
t quantiles, math.erfc / the regularized incomplete beta) on a constructed study.sqlite."""

from __future__ import annotations

import json
import math
import sqlite3

import pytest
from scipy.special import betainc

from app.cli import main
from app.runtime.study_index import StudyIndex

Z = 1.959963984540054  # 97.5 % normal quantile
T975 = {3: 3.182446305284263, 4: 2.776445105197799, 5: 2.570581835636314}

# (assistance, intent_adjusted) -> list of (outcome, time_s, attempts)
CUTTING = {
    ("none", 0): [("success", 20.0, 3), ("failure", 35.0, 5), ("failure", 28.0, 4),
                  ("success", 18.0, 2), ("failure", 40.0, 6), ("failure", 25.0, 3)],
    ("guidance", 1): [("success", 12.0, 2), ("success", 15.0, 2), ("failure", 30.0, 4),
                      ("success", 10.0, 1), ("success", 14.0, 3)],
    ("guidance", 0): [("success", 16.0, 2), ("failure", 22.0, 3), ("success", 19.0, 3),
                      ("failure", 31.0, 5), ("failure", 27.0, 2), ("success", 17.0, 1)],
    ("boundary", 1): [("success", 9.0, 1), ("success", 11.0, 2), ("success", 8.5, 1),
                      ("success", 12.5, 2)],
    ("boundary", 0): [("failure", 21.0, 3), ("success", 13.0, 2), ("failure", 26.0, 4),
                      ("failure", 24.0, 2), ("failure", 29.0, 3)],
}  # fmt: skip


def build_constructed_study(folder):
    idx = StudyIndex(folder, study="constructed")
    idx.set_meta("simulated", False)
    n = 0
    for (aid, adj), trials in CUTTING.items():
        for k, (outcome, t, a) in enumerate(trials):
            idx.insert_trial(
                participant=f"P{k:02d}", task="cutting", assistance=aid, intent_adjusted=adj,
                trial_index=0, position=n, seed=n, outcome=outcome,
                success=int(outcome == "success"), time_s=t, attempts=a, simulated=0,
                started_at="2026-01-01T00:00:00Z", complete=1,
            )  # fmt: skip
            n += 1
    # left out of the statistics: aborted, incomplete (killed), not run
    common = dict(participant="P99", task="cutting", assistance="none", intent_adjusted=0)
    idx.insert_trial(**common, trial_index=1, position=n, seed=1, outcome="aborted", success=0,
                     time_s=1.0, attempts=9, failure_reason="e-stop", simulated=0,
                     started_at="x", complete=1)  # fmt: skip
    idx.insert_trial(**common, trial_index=2, position=n + 1, seed=2, simulated=0,
                     started_at="x", complete=0)  # fmt: skip
    idx.insert_trial(
        **common,
        trial_index=3,
        position=n + 2,
        seed=3,
        outcome="success",
        success=1,
        time_s=1.0,
        attempts=1,
        simulated=0,
        started_at="x",
        complete=0,
    )  # fmt: skip  (lost data: not complete)
    idx.insert_trial(**common, trial_index=4, position=n + 3, seed=4, simulated=0, complete=0)
    idx.close()


def _agresti_coull(x, n):
    nt = n + Z * Z
    p = (x + Z * Z / 2) / nt
    h = Z * math.sqrt(p * (1 - p) / nt)
    return max(0.0, p - h), min(1.0, p + h)


def _t_ci(values):
    n = len(values)
    m = sum(values) / n
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    h = T975[n - 1] * sd / math.sqrt(n)
    return m, m - h, m + h


def _student(a, b):
    na, nb = len(a), len(b)
    ma, mb = sum(a) / na, sum(b) / nb
    ss = sum((v - ma) ** 2 for v in a) + sum((v - mb) ** 2 for v in b)
    sp2 = ss / (na + nb - 2)
    t = (ma - mb) / math.sqrt(sp2 * (1 / na + 1 / nb))
    df = na + nb - 2
    p = betainc(df / 2, 0.5, df / (df + t * t))  # two-sided, the t CDF via the beta
    return t, df, p


def _n1_chi2(x1, n1, x2, n2):
    n = n1 + n2
    a, b, c, d = x1, n1 - x1, x2, n2 - x2
    chi2 = (a * d - b * c) ** 2 * (n - 1) / ((a + b) * (c + d) * (a + c) * (b + d))
    return chi2, math.erfc(math.sqrt(chi2 / 2))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from app.study.report import build_report

    folder = tmp_path_factory.mktemp("runs") / "constructed"
    build_constructed_study(folder)
    return build_report(folder), folder


def test_counts_and_exclusions(report):
    r, _ = report
    c = r["counts"]
    assert c["analysed"] == sum(len(v) for v in CUTTING.values())
    assert (c["aborted"], c["incomplete"], c["not_run"]) == (1, 2, 1)
    assert r["label"] == "" and not r["simulated"]
    none = next(x for x in r["conditions"] if x["assistance"] == "none")
    assert none["n"] == 6 and none["aborted"] == 1


def test_condition_figures_match_independent_computation(report):
    r, _ = report
    for (aid, adj), trials in CUTTING.items():
        row = next(
            x for x in r["conditions"]
            if x["assistance"] == aid and x["intent_adjusted"] == bool(adj)
        )  # fmt: skip
        n = len(trials)
        x = sum(o == "success" for o, _, _ in trials)
        assert row["n"] == n and row["successes"] == x
        assert row["success"]["estimate"] == pytest.approx((x + 1) / (n + 2), abs=1e-12)
        lo, hi = _agresti_coull(x, n)
        assert row["success"]["low"] == pytest.approx(lo, abs=1e-9)
        assert row["success"]["high"] == pytest.approx(hi, abs=1e-9)
        m, lo, hi = _t_ci([math.log(t) for _, t, _ in trials])  # failures included
        assert row["time_s"]["estimate"] == pytest.approx(math.exp(m), rel=1e-9)
        assert row["time_s"]["low"] == pytest.approx(math.exp(lo), rel=1e-9)
        assert row["time_s"]["high"] == pytest.approx(math.exp(hi), rel=1e-9)
        m, lo, hi = _t_ci([float(a) for _, _, a in trials])
        assert row["attempts"]["estimate"] == pytest.approx(m, rel=1e-12)
        assert (row["attempts"]["low"], row["attempts"]["high"]) == (
            pytest.approx(lo, rel=1e-9),
            pytest.approx(hi, rel=1e-9),
        )
        ok = [t for o, t, _ in trials if o == "success"]
        geo_ok = math.exp(sum(math.log(t) for t in ok) / len(ok))
        assert row["time_s_successful_only"]["estimate"] == pytest.approx(geo_ok, rel=1e-9)


def test_n1_chi_square_and_t_tests_match_independent_computation(report):
    r, _ = report
    labels = {
        k: next(
            x["label"] for x in r["conditions"] if (x["assistance"], int(x["intent_adjusted"])) == k
        )
        for k in CUTTING
    }  # noqa: E501
    tests = r["proportion_tests"]
    assert len(tests) == 10  # every two of the 5 conditions
    for ka, kb in [(("none", 0), ("boundary", 1)), (("guidance", 1), ("guidance", 0))]:
        t = next(t for t in tests if {t["a"], t["b"]} == {labels[ka], labels[kb]})
        xa = sum(o == "success" for o, _, _ in CUTTING[ka])
        xb = sum(o == "success" for o, _, _ in CUTTING[kb])
        chi2, p = _n1_chi2(xa, len(CUTTING[ka]), xb, len(CUTTING[kb]))
        assert t["chi2_n1"] == pytest.approx(chi2, rel=1e-9)
        assert t["p"] == pytest.approx(p, rel=1e-9)
        assert t["p"] <= t["p_holm"] <= 1.0
    assert len(r["t_tests"]) == 4
    for aid in ("guidance", "boundary"):
        adj, notadj = CUTTING[(aid, 1)], CUTTING[(aid, 0)]
        for measure, get in (("log_time", lambda v: math.log(v[1])), ("attempts", lambda v: v[2])):
            row = next(t for t in r["t_tests"] if (t["assistance"], t["measure"]) == (aid, measure))
            t, df, p = _student([get(v) for v in adj], [get(v) for v in notadj])
            assert row["t"] == pytest.approx(t, rel=1e-9)
            assert row["df"] == df
            assert row["p"] == pytest.approx(p, rel=1e-9)


def test_cli_json_text_and_html(report, capsys):
    _, folder = report
    assert main(["study", "report", str(folder), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["counts"]["analysed"] == 26 and data["label"] == ""
    out = folder / "out" / "r.html"
    assert main(["study", "report", str(folder), "--html", str(out)]) == 0
    text = capsys.readouterr().out
    assert "N-1 chi-square" in text and "SIMULATION" not in text
    assert out.exists() and (out.parent / "cutting_success.png").exists()
    assert "data:image/png;base64," in out.read_text()


def test_simulated_study_says_simulation_everywhere(tmp_path, capsys):
    folder = tmp_path / "sim"
    build_constructed_study(folder)
    db = sqlite3.connect(folder / "study.sqlite")
    db.execute("UPDATE trials SET simulated = 1")
    db.commit()
    db.close()
    assert main(["study", "report", str(folder), "--html"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("SIMULATION") and text.rstrip().endswith("not people.")
    html = (folder / "report" / "report.html").read_text()
    assert html.count("SIMULATION") >= 3 and "simulation-banner" in html
    assert main(["study", "report", str(folder), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["label"] == "SIMULATION"


def test_report_of_a_missing_folder_is_a_clear_error(tmp_path, capsys):
    assert main(["study", "report", str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err
