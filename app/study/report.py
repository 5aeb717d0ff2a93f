"""A study's analysis (SPEC 8) from its folder's ``study.sqlite``: per task and
condition, over every complete trial that was not aborted, n, success, time and
attempts with their intervals; N-1 chi-square tests between the success proportions of
every two conditions of a task; two-sample t-tests (log time, attempts) between
intent-adjusted and not adjusted for each aid. A study with simulated trials says
SIMULATION in every output (text, JSON, figures, HTML).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

from app.runtime.study_index import StudyIndex, utc_now_iso
from app.study import stats
from app.study.protocol import Condition

SIMULATION = "SIMULATION"
CONDITION_ORDER = (("none", False), ("guidance", False), ("guidance", True))
CONDITION_ORDER += (("boundary", False), ("boundary", True))


def _condition(row: dict) -> Condition:
    return Condition(row["task"], row["assistance"], bool(row["intent_adjusted"]))


def _sort_key(c: Condition) -> tuple:
    return (c.task, CONDITION_ORDER.index((c.assistance, c.intent_adjusted)))


def condition_summary(rows: list[dict]) -> dict[str, Any]:
    """The statistics of one condition's analysed trials (complete, not aborted)."""
    n = len(rows)
    x = sum(int(r["success"]) for r in rows)
    timed = [r for r in rows if r["time_s"] is not None and r["time_s"] > 0]
    times = [float(r["time_s"]) for r in timed]
    times_ok = [float(r["time_s"]) for r in timed if r["success"]]
    attempts = [float(r["attempts"]) for r in rows if r["attempts"] is not None]
    return {
        "n": n,
        "successes": x,
        "success": stats.laplace_success(x, n).as_dict(),
        "time_s": stats.geometric_mean_time(times).as_dict(),
        "time_s_successful_only": stats.geometric_mean_time(times_ok).as_dict(),
        "time_s_left_out": n - len(timed),
        "attempts": stats.mean_with_t_interval(attempts).as_dict(),
    }


def build_report(folder: str | Path) -> dict[str, Any]:
    """The whole analysis of the study in ``folder`` as plain data (JSON-ready)."""
    folder = Path(folder)
    with StudyIndex(folder) as index:
        rows = index.trials()
        name = index.meta("study", folder.name)
        meta_sim = index.meta("simulated")
    simulated = bool(meta_sim) or any(r["simulated"] for r in rows)
    complete = [r for r in rows if r["complete"] and r["outcome"] is not None]
    analysed = [r for r in complete if r["outcome"] in ("success", "failure")]
    aborted = [r for r in complete if r["outcome"] == "aborted"]
    groups: dict[Condition, list[dict]] = {}
    for r in analysed:
        groups.setdefault(_condition(r), []).append(r)
    aborted_by: dict[Condition, int] = {}
    for r in aborted:
        aborted_by[_condition(r)] = aborted_by.get(_condition(r), 0) + 1
    conditions = []
    for c in sorted(set(groups) | set(aborted_by), key=_sort_key):
        conditions.append(
            {
                "task": c.task,
                "assistance": c.assistance,
                "intent_adjusted": c.intent_adjusted,
                "label": c.label,
                "aborted": aborted_by.get(c, 0),
                **condition_summary(groups.get(c, [])),
            }
        )
    return {
        "label": SIMULATION if simulated else "",
        "simulated": simulated,
        "study": name,
        "folder": str(folder),
        "generated_at": utc_now_iso(),
        "counts": {
            "trials": len(rows),
            "analysed": len(analysed),
            "aborted": len(aborted),
            "incomplete": sum(1 for r in rows if r["started_at"] and not r["complete"]),
            "not_run": sum(1 for r in rows if not r["started_at"] and not r["complete"]),
            "participants": len({r["participant"] for r in analysed}),
        },
        "conditions": conditions,
        "proportion_tests": _proportion_tests(groups),
        "t_tests": _t_tests(groups),
        "aborted_reasons": sorted({str(r["failure_reason"]) for r in aborted}),
        "method": METHOD,
    }


METHOD = (
    "Per task and condition, over all complete trials that were not aborted: success as "
    "the Laplace estimate (x+1)/(n+2) with a 95% adjusted-Wald (Agresti-Coull) interval; "
    "time as the geometric mean of time_s over all those trials (failures included; "
    "trials with time_s <= 0 have no logarithm and are left out, counted), with the 95% "
    "t interval of the mean log time transformed back; attempts as the arithmetic mean "
    "with a 95% t interval. N-1 chi-square tests between the success proportions of every "
    "two conditions of a task (p uncorrected, and Holm-adjusted within the task); "
    "Student's two-sample t-tests on log time and on attempts between intent-adjusted "
    "and not adjusted for each aid. scipy and statsmodels compute every figure."
)


def _proportion_tests(groups: dict[Condition, list[dict]]) -> list[dict]:
    out = []
    for task in sorted({c.task for c in groups}):
        conds = sorted((c for c in groups if c.task == task), key=_sort_key)
        tests = []
        for a, b in itertools.combinations(conds, 2):
            ra, rb = groups[a], groups[b]
            xa, xb = sum(int(r["success"]) for r in ra), sum(int(r["success"]) for r in rb)
            res = stats.n_minus_one_chi_square(xa, len(ra), xb, len(rb))
            tests.append(
                {
                    "task": task,
                    "a": a.label,
                    "b": b.label,
                    "successes_a": xa,
                    "n_a": len(ra),
                    "successes_b": xb,
                    "n_b": len(rb),
                    "chi2_n1": res.statistic,
                    "p": res.p,
                    "note": res.note,
                }
            )
        for t, p in zip(tests, stats.holm([t["p"] for t in tests]), strict=True):
            t["p_holm"] = p
        out.extend(tests)
    return out


def _t_tests(groups: dict[Condition, list[dict]]) -> list[dict]:
    out = []
    for task in sorted({c.task for c in groups}):
        for aid in ("guidance", "boundary"):
            adj = groups.get(Condition(task, aid, True))
            not_adj = groups.get(Condition(task, aid, False))
            if not adj or not not_adj:
                continue
            for measure in ("log_time", "attempts"):
                if measure == "log_time":
                    a = [math.log(r["time_s"]) for r in adj if (r["time_s"] or 0) > 0]
                    b = [math.log(r["time_s"]) for r in not_adj if (r["time_s"] or 0) > 0]
                else:
                    a = [float(r["attempts"]) for r in adj if r["attempts"] is not None]
                    b = [float(r["attempts"]) for r in not_adj if r["attempts"] is not None]
                res = stats.two_sample_t_test(a, b)
                out.append(
                    {
                        "task": task,
                        "assistance": aid,
                        "measure": measure,
                        "n_adjusted": len(a),
                        "n_not_adjusted": len(b),
                        "t": res.statistic,
                        "df": res.df,
                        "p": res.p,
                        "note": res.note,
                    }
                )
    return out


def fmt_number(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def fmt_interval(d: dict, digits: int = 2, scale: float = 1.0) -> str:
    if d["estimate"] is None:
        return "-"
    est = fmt_number(d["estimate"] * scale, digits)
    if d["low"] is None:
        return f"{est} [-]"
    return (
        f"{est} [{fmt_number(d['low'] * scale, digits)}, {fmt_number(d['high'] * scale, digits)}]"
    )


def report_text(report: dict[str, Any]) -> str:
    """The report as plain text (the CLI's default output)."""
    label = f"{report['label']} " if report["label"] else ""
    c = report["counts"]
    lines = [
        f"{label}study {report['study']} ({report['folder']})",
        f"{c['analysed']} trials analysed from {c['participants']} participant(s); "
        f"{c['aborted']} aborted (left out), {c['incomplete']} incomplete, "
        f"{c['not_run']} not run",
        "",
        f"{'task':<9} {'condition':<38} {'n':>3}  {'success % [95% CI]':<22} "
        f"{'time s (geo) [95% CI]':<24} {'attempts [95% CI]':<20}",
    ]
    for r in report["conditions"]:
        lines.append(
            f"{r['task']:<9} {r['label']:<38} {r['n']:>3}  "
            f"{fmt_interval(r['success'], 1, 100.0):<22} {fmt_interval(r['time_s']):<24} "
            f"{fmt_interval(r['attempts']):<20}"
        )
    lines += ["", "N-1 chi-square between success proportions (p, Holm-adjusted p):"]
    for t in report["proportion_tests"]:
        lines.append(
            f"  {t['task']:<9} {t['a']} vs {t['b']}: chi2 {fmt_number(t['chi2_n1'])}, "
            f"p {fmt_number(t['p'], 3)}, p_holm {fmt_number(t['p_holm'], 3)} {t['note']}".rstrip()
        )
    lines += ["", "two-sample t-tests, intent-adjusted vs not adjusted:"]
    for t in report["t_tests"]:
        lines.append(
            f"  {t['task']:<9} {t['assistance']:<9} {t['measure']:<9} "
            f"n {t['n_adjusted']}/{t['n_not_adjusted']}: t {fmt_number(t['t'])}, "
            f"df {fmt_number(t['df'], 0)}, p {fmt_number(t['p'], 3)} {t['note']}".rstrip()
        )
    if report["label"]:
        lines += ["", f"{report['label']}: simulated operators, not people."]
    return "\n".join(lines)


def report_markdown(report: dict[str, Any]) -> str:
    """The report's condition table as markdown, for the console's study panel (the same
    figures as :func:`report_text` and the HTML report)."""
    c = report["counts"]
    label = f"**{report['label']}** · " if report["label"] else ""
    lines = [
        f"{label}study **{report['study']}**: {c['analysed']} trials analysed from "
        f"{c['participants']} participant(s); {c['aborted']} aborted (left out), "
        f"{c['incomplete']} incomplete, {c['not_run']} not run",
        "",
        "| task | condition | n | success % [95% CI] | time s (geo) [95% CI] | attempts |",
        "| --- | --- | ---: | --- | --- | --- |",
    ]
    for r in report["conditions"]:
        lines.append(
            f"| {r['task']} | {r['label']} | {r['n']} | {fmt_interval(r['success'], 1, 100.0)} "
            f"| {fmt_interval(r['time_s'])} | {fmt_interval(r['attempts'])} |"
        )
    if report["label"]:
        lines += ["", f"{report['label']}: simulated operators, not people."]
    return "\n".join(lines)
