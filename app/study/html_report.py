"""The study report as one self-contained HTML page (figures embedded as PNG data)."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

from app.study.report import METHOD, fmt_interval, fmt_number

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: left; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.banner { background: #d62728; color: white; font-weight: bold; padding: .5em 1em;
          letter-spacing: .1em; }
.figs img { max-width: 49%; border: 1px solid #ddd; margin: .2em 0; }
.method { font-size: .85em; color: #444; }
"""


def _e(v: Any) -> str:
    return html.escape(str(v))


def render_html(report: dict[str, Any], figures: list[Path]) -> str:
    label = report.get("label") or ""
    c = report["counts"]
    title = f"{label + ' ' if label else ''}study report: {report['study']}"
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{_e(title)}</title><style>{STYLE}</style></head><body>",
    ]
    if label:
        parts.append(
            f"<div class='banner' id='simulation-banner'>{_e(label)}: simulated operators, "
            "not people. These figures describe the simulation.</div>"
        )
    parts += [
        f"<h1>{_e(title)}</h1>",
        f"<p>Folder <code>{_e(report['folder'])}</code>, generated {_e(report['generated_at'])}."
        f" {c['analysed']} trials analysed from {c['participants']} participant(s);"
        f" {c['aborted']} aborted (left out of the statistics), {c['incomplete']}"
        f" incomplete, {c['not_run']} not run.</p>",
    ]
    for task in sorted({r["task"] for r in report["conditions"]}):
        parts.append(f"<h2>{_e(label + ' ' if label else '')}{_e(task)}</h2>")
        parts.append(
            "<table class='conditions'><tr><th>condition</th><th>n</th><th>successes</th>"
            "<th>success % [95% CI]</th><th>time s, geometric mean [95% CI]</th>"
            "<th>time s, successful only</th><th>attempts [95% CI]</th><th>aborted</th></tr>"
        )
        for r in report["conditions"]:
            if r["task"] != task:
                continue
            parts.append(
                f"<tr><td>{_e(r['label'])}</td><td class='num'>{r['n']}</td>"
                f"<td class='num'>{r['successes']}</td>"
                f"<td class='num'>{_e(fmt_interval(r['success'], 1, 100.0))}</td>"
                f"<td class='num'>{_e(fmt_interval(r['time_s']))}</td>"
                f"<td class='num'>{_e(fmt_interval(r['time_s_successful_only']))}</td>"
                f"<td class='num'>{_e(fmt_interval(r['attempts']))}</td>"
                f"<td class='num'>{r['aborted']}</td></tr>"
            )
        parts.append("</table>")
        figs = [f for f in figures if f.name.startswith(f"{task}_")]
        parts.append("<div class='figs'>")
        for f in figs:
            data = base64.b64encode(f.read_bytes()).decode("ascii")
            parts.append(f"<img alt='{_e(f.stem)}' src='data:image/png;base64,{data}'>")
        parts.append("</div>")
        parts.append("<h3>N-1 chi-square between success proportions</h3>")
        parts.append(
            "<table class='chi2'><tr><th>a</th><th>b</th><th>x/n a</th><th>x/n b</th>"
            "<th>chi2 (N-1)</th><th>p</th><th>p (Holm)</th><th>note</th></tr>"
        )
        for t in report["proportion_tests"]:
            if t["task"] == task:
                parts.append(
                    f"<tr><td>{_e(t['a'])}</td><td>{_e(t['b'])}</td>"
                    f"<td class='num'>{t['successes_a']}/{t['n_a']}</td>"
                    f"<td class='num'>{t['successes_b']}/{t['n_b']}</td>"
                    f"<td class='num'>{fmt_number(t['chi2_n1'])}</td>"
                    f"<td class='num'>{fmt_number(t['p'], 3)}</td>"
                    f"<td class='num'>{fmt_number(t['p_holm'], 3)}</td>"
                    f"<td>{_e(t['note'])}</td></tr>"
                )
        parts.append("</table>")
        parts.append("<h3>Two-sample t-tests: intent-adjusted vs not adjusted</h3>")
        parts.append(
            "<table class='ttest'><tr><th>aid</th><th>measure</th><th>n adjusted</th>"
            "<th>n not adjusted</th><th>t</th><th>df</th><th>p</th><th>note</th></tr>"
        )
        for t in report["t_tests"]:
            if t["task"] == task:
                parts.append(
                    f"<tr><td>{_e(t['assistance'])}</td><td>{_e(t['measure'])}</td>"
                    f"<td class='num'>{t['n_adjusted']}</td>"
                    f"<td class='num'>{t['n_not_adjusted']}</td>"
                    f"<td class='num'>{fmt_number(t['t'])}</td>"
                    f"<td class='num'>{fmt_number(t['df'], 0)}</td>"
                    f"<td class='num'>{fmt_number(t['p'], 3)}</td><td>{_e(t['note'])}</td></tr>"
                )
        parts.append("</table>")
    if report["aborted_reasons"]:
        parts.append("<h2>Aborted trials' reasons</h2><ul>")
        parts += [f"<li>{_e(r)}</li>" for r in report["aborted_reasons"]]
        parts.append("</ul>")
    parts.append(f"<h2>Method</h2><p class='method'>{_e(METHOD)}</p>")
    if label:
        parts.append(f"<p class='banner'>{_e(label)}</p>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_html_report(report: dict[str, Any], out: str | Path, *, folder: str | Path) -> Path:
    """The HTML report at ``out`` with its PNG figures beside it (and embedded)."""
    from app.study.figures import interval_figures

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figures = interval_figures(report, out.parent)
    out.write_text(render_html(report, figures))
    return out
