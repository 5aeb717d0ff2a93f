"""Interval plots like the paper's (matplotlib, PNG): per task, success (Laplace
estimate, Agresti-Coull 95 %), time (geometric mean, 95 % t interval on log time) and
attempts (mean, 95 % t interval), one point with its interval per condition. Figures of
a simulated study carry SIMULATION in their title and across the plot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

MEASURES = (
    ("success", "success", "success rate (Laplace, 95% adjusted-Wald)", 100.0, "%"),
    ("time", "time_s", "time (geometric mean, 95% t on log time)", 1.0, "s"),
    ("attempts", "attempts", "attempts (mean, 95% t)", 1.0, ""),
)
COLOURS = {"none": "#555555", "guidance": "#1f77b4", "boundary": "#d62728"}


def interval_figures(report: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Write ``<task>_<measure>.png`` into ``out_dir``; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    label = report.get("label") or ""
    written = []
    for task in sorted({c["task"] for c in report["conditions"]}):
        conds = [c for c in report["conditions"] if c["task"] == task]
        for name, key, title, scale, unit in MEASURES:
            fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=110)
            for i, c in enumerate(conds):
                d = c[key]
                if d["estimate"] is None:
                    continue
                est = d["estimate"] * scale
                colour = COLOURS[c["assistance"]]
                marker = "s" if c["intent_adjusted"] else "o"
                if d["low"] is not None:
                    lo, hi = d["low"] * scale, d["high"] * scale
                    ax.errorbar(
                        [i], [est], yerr=[[est - lo], [hi - est]], fmt=marker, color=colour,
                        capsize=5, markersize=7,
                    )  # fmt: skip
                else:
                    ax.plot([i], [est], marker, color=colour, markersize=7)
                ax.annotate(
                    f"n={d['n']}", (i, est), textcoords="offset points", xytext=(8, -3),
                    fontsize=7, color="#333333",
                )  # fmt: skip
            ax.set_xticks(range(len(conds)))
            ax.set_xticklabels([c["label"].replace(", ", "\n") for c in conds], fontsize=7)
            ax.set_xlim(-0.5, len(conds) - 0.5)
            ax.set_ylabel(f"{name} ({unit})" if unit else name)
            if name == "success":
                ax.set_ylim(0, 100)
            ax.grid(axis="y", alpha=0.3)
            prefix = f"{label} " if label else ""
            ax.set_title(f"{prefix}{task}: {title}", fontsize=9)
            if label:
                ax.text(
                    0.5, 0.5, label, transform=ax.transAxes, ha="center", va="center",
                    fontsize=36, color="#d62728", alpha=0.12, rotation=15,
                )  # fmt: skip
            fig.tight_layout()
            path = out_dir / f"{task}_{name}.png"
            fig.savefig(path)
            plt.close(fig)
            written.append(path)
    return written
