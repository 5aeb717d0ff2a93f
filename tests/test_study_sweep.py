"""``gazeguide study sweep`` (SIMULATION) on a tiny sweep of real simulated trials: the
table's failure rates against an independent count from the study's sqlite, the
paper's people beside the paper sets (labelled as theirs), and for a grid a
recommended (theta, H, S) with its uncertainty, checked against an independent
computation."""

from __future__ import annotations

import json
import math
import sqlite3

import pytest
from scipy.stats import chi2

from app.cli import main
from app.config.controller import PAPER_SETS
from app.study import sweep

pytestmark = pytest.mark.slow

# SPEC 6: the paper's people, failure rate in % per set (cutting, grasping), typed in
# here from the SPEC (not read from the code under test)
SPEC6_PEOPLE_PCT = {
    "1": (64, 65),
    "2": (50, 42),
    "3": (64, 58),
    "4": (64, 73),
    "5": (71, 38),
    "6": (50, 65),
    "7": (50, 48),
    "8": (57, 44),
}
# SPEC 6: the paper's sets as (theta deg, H cm, S cm)
SPEC6_SETS = {
    "1": (30, 5, 3),
    "2": (30, 5, 5),
    "3": (30, 10, 3),
    "4": (30, 10, 5),
    "5": (60, 5, 3),
    "6": (60, 5, 5),
    "7": (60, 10, 3),
    "8": (60, 10, 5),
}
Z95 = 1.959963984540054  # the normal quantile of 0.975


def _sweep_cli(runs, *args: str) -> list[str]:
    return ["study", "sweep", "--runs-dir", str(runs), "--no-progress", *args]


def _stored_counts(folder) -> dict[str, tuple[int, int]]:
    """Per parameter set: (n, failures) over the complete trials that were not aborted,
    counted straight from the study's sqlite."""
    con = sqlite3.connect(folder / "study.sqlite")
    try:
        rows = con.execute(
            "SELECT parameter_set, COUNT(*), SUM(outcome = 'failure') FROM trials "
            "WHERE complete = 1 AND outcome IN ('success', 'failure') GROUP BY parameter_set"
        ).fetchall()
    finally:
        con.close()
    return {label: (int(n), int(f)) for label, n, f in rows}


def _agresti_coull(x: int, n: int) -> tuple[float, float]:
    """The 95 % adjusted-Wald interval of x out of n, by its formula (clipped to [0, 1])."""
    n_t = n + Z95**2
    p_t = (x + Z95**2 / 2.0) / n_t
    half = Z95 * math.sqrt(p_t * (1.0 - p_t) / n_t)
    return max(0.0, p_t - half), min(1.0, p_t + half)


def _n_minus_one_chi_square_p(x1: int, n1: int, x2: int, n2: int) -> float | None:
    """Campbell's N-1 chi-square p of two proportions, by its formula (None when a
    margin is empty: the statistic is undefined)."""
    a, b, c, d = x1, n1 - x1, x2, n2 - x2
    n = n1 + n2
    margins = (a + b) * (c + d) * (a + c) * (b + d)
    if margins == 0:
        return None
    stat = (a * d - b * c) ** 2 * (n - 1) / margins
    return float(chi2.sf(stat, 1))


def _check_rates(table: dict, counts: dict[str, tuple[int, int]]) -> None:
    for s in table["sets"]:
        n, failures = counts.get(s["set"], (0, 0))
        assert (s["n"], s["failures"]) == (n, failures), s["set"]
        assert s["failure_pct"] == pytest.approx(100.0 * failures / n)
        lap = s["failure_laplace"]
        assert lap["estimate"] == pytest.approx((failures + 1) / (n + 2))
        low, high = _agresti_coull(failures, n)
        assert lap["low"] == pytest.approx(low, abs=1e-9)
        assert lap["high"] == pytest.approx(high, abs=1e-9)
        assert lap["n"] == n


def test_paper_sweep_table_matches_the_stored_trials(tmp_path, capsys):
    runs = tmp_path / "runs"
    args = ["--task", "grasping", "--sets", "paper", "--operators", "2", "--trials", "1",
            "--max-sim-s", "10", "--workers", "2"]  # fmt: skip
    assert main(_sweep_cli(runs, *args, "--json")) == 0
    table = json.loads(capsys.readouterr().out)
    folder = runs / "sweep-grasping-paper"
    assert table["label"] == "SIMULATION" and table["task"] == "grasping"
    assert "SIMULATION" in table["note"] and "paper's people" in table["note"]
    assert [s["set"] for s in table["sets"]] == [str(i) for i in range(1, 9)]
    counts = _stored_counts(folder)
    assert sum(n for n, _ in counts.values()) == 16  # 8 sets x 2 operators x 1 trial
    assert all(n == 2 for n, _ in counts.values()) and len(counts) == 8
    _check_rates(table, counts)
    for s in table["sets"]:
        theta, h_cm, s_cm = SPEC6_SETS[s["set"]]
        assert (s["wall_angle_deg"], s["height_cm"], s["bottom_radius_cm"]) == (theta, h_cm, s_cm)
        # the paper's people beside the simulated rate: grasping is the second figure
        assert s["paper_people_failure_pct"] == SPEC6_PEOPLE_PCT[s["set"]][1]
        assert s["aborted"] == 0

    # every set ran by the same simulated operators on the same scenes, boundary on,
    # no intent adjustment; each trial stored whole
    con = sqlite3.connect(folder / "study.sqlite")
    try:
        rows = con.execute(
            "SELECT participant, trial_index, parameter_set, seed, population_member, "
            "assistance, intent_adjusted, simulated, complete, bottom_radius_m, height_m, "
            "wall_angle_deg, finished_at FROM trials"
        ).fetchall()
    finally:
        con.close()
    scenes: dict[tuple, set] = {}
    for (who, k, label, seed, member, assist, adjusted, simulated, complete,
         s_m, h_m, theta, _) in rows:  # fmt: skip
        assert (assist, adjusted, simulated, complete) == ("boundary", 0, 1, 1)
        b = PAPER_SETS[int(label)]
        assert (s_m, h_m, theta) == (b.bottom_radius_m, b.height_m, b.wall_angle_deg)
        scenes.setdefault((who, k), set()).add((seed, member))
    assert len(scenes) == 2 and all(len(v) == 1 for v in scenes.values())
    finished = sorted(r[-1] for r in rows)

    # the text table (a rerun: resumes, runs nothing again) says who is who
    assert main(_sweep_cli(runs, *args)) == 0
    text = capsys.readouterr().out
    assert text.startswith("SIMULATION boundary-parameter sweep, grasping")
    assert "paper people fail %" in text
    assert "paper people fail %: the paper's human participants (SPEC 6), not SIMULATION" in text
    for s in table["sets"]:
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{s['set']} "))
        assert line.split()[-1] == str(SPEC6_PEOPLE_PCT[s["set"]][1])
        assert line.split()[4] == str(s["n"])
    con = sqlite3.connect(folder / "study.sqlite")
    try:
        again = sorted(r[0] for r in con.execute("SELECT finished_at FROM trials"))
    finally:
        con.close()
    assert again == finished


def test_cutting_sweep_shows_the_cutting_figures(tmp_path, capsys):
    runs = tmp_path / "runs"
    args = ["--task", "cutting", "--operators", "1", "--trials", "1", "--max-sim-s", "2",
            "--json"]  # fmt: skip
    assert main(_sweep_cli(runs, *args)) == 0
    table = json.loads(capsys.readouterr().out)
    _check_rates(table, _stored_counts(runs / "sweep-cutting-paper"))
    assert [s["paper_people_failure_pct"] for s in table["sets"]] == [
        SPEC6_PEOPLE_PCT[str(i)][0] for i in range(1, 9)
    ]


def test_grid_covers_the_ranges_finer_than_the_paper():
    grid = sweep.grid_sets()
    values = list(grid.values())
    assert len(set(values)) == len(values)
    for s_m, h_m, theta in values:  # SPEC 6's ranges: S 1-7 cm, H 0-15 cm, theta 5-85 deg
        assert 0.01 <= s_m <= 0.07 and 0.0 <= h_m <= 0.15 and 5.0 <= theta <= 85.0
    for i in range(3):  # finer than the paper's two values per parameter
        assert len({v[i] for v in values}) > len({v[i] for v in sweep.paper_sets().values()})


def test_grid_sweep_recommends_a_set_with_its_uncertainty(tmp_path, capsys, monkeypatch):
    # three candidates (a grid of the ranges' corners) to keep the run short; the
    # recommendation's rule is the same for the full grid
    small = {
        "t20-H5-S6": (0.06, 0.05, 20.0),
        "t80-H15-S2": (0.02, 0.15, 80.0),
        "t40-H10-S4": (0.04, 0.10, 40.0),
    }
    monkeypatch.setattr(sweep, "grid_sets", lambda: dict(small))
    runs = tmp_path / "runs"
    args = ["--task", "grasping", "--sets", "grid", "--operators", "2", "--trials", "1",
            "--max-sim-s", "10"]  # fmt: skip
    assert main(_sweep_cli(runs, *args, "--json")) == 0
    table = json.loads(capsys.readouterr().out)
    assert table["label"] == "SIMULATION" and table["sets_kind"] == "grid"
    assert [s["set"] for s in table["sets"]] == list(small)
    assert all(s["paper_people_failure_pct"] is None for s in table["sets"])  # no paper figure
    counts = _stored_counts(runs / "sweep-grasping-grid")
    _check_rates(table, counts)

    # the recommendation: the lowest Laplace failure estimate (the first of a tie), with
    # its interval, and the sets an N-1 chi-square cannot tell from it (p >= 0.05)
    laplace = {label: (f + 1) / (n + 2) for label, (n, f) in counts.items()}
    best = min(small, key=lambda label: laplace[label])
    rec = table["recommended"]
    assert rec["set"] == best
    s_m, h_m, theta = small[best]
    assert (rec["wall_angle_deg"], rec["height_cm"], rec["bottom_radius_cm"]) == (
        theta, round(h_m * 100, 3), round(s_m * 100, 3),
    )  # fmt: skip
    n, f = counts[best]
    low, high = _agresti_coull(f, n)
    assert rec["failure_laplace"]["estimate"] == pytest.approx(laplace[best])
    assert rec["failure_laplace"]["low"] == pytest.approx(low, abs=1e-9)
    assert rec["failure_laplace"]["high"] == pytest.approx(high, abs=1e-9)
    assert rec["failure_laplace"]["low"] <= rec["failure_laplace"]["estimate"]
    assert rec["failure_laplace"]["estimate"] <= rec["failure_laplace"]["high"]
    alike = []
    for label in small:
        if label == best:
            continue
        n_other, f_other = counts[label]
        p = _n_minus_one_chi_square_p(f, n, f_other, n_other)
        if p is None or p >= 0.05:
            alike.append(label)
    assert rec["not_distinguishable_from"] == alike

    assert main(_sweep_cli(runs, *args)) == 0
    text = capsys.readouterr().out
    assert text.startswith("SIMULATION boundary-parameter sweep, grasping")
    assert f"recommended (lowest simulated failure): set {best} (theta {theta:g} deg" in text
