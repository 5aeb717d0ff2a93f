"""Reliability diagram (PNG) of an evaluation: the model and the dwell baseline."""

from __future__ import annotations

from pathlib import Path

from app.intent.evaluate import Evaluation


def write_reliability_png(evaluation: Evaluation, path: Path, *, title: str) -> Path:
    """Observed fraction of intent against mean predicted probability, 10 bins, with
    the number of windows per bin below. Writes ``path`` (PNG) and returns it."""
    import matplotlib

    matplotlib.use("Agg")  # no display: files only
    import matplotlib.pyplot as plt

    pooled = evaluation.pooled
    fig, (ax, axn) = plt.subplots(
        2, 1, figsize=(6.0, 6.5), gridspec_kw={"height_ratios": [3, 1]}, sharex=True
    )
    try:
        ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfectly calibrated")
        series = [("model (naive Bayes)", pooled["reliability"], "tab:blue", pooled.get("auc"))]
        if pooled.get("dwell_reliability") is not None:
            series.append(
                ("dwell baseline", pooled["dwell_reliability"], "tab:orange", pooled["dwell_auc"])
            )
        width = 0.1 / (len(series) + 1)
        for k, (name, table, color, auc) in enumerate(series):
            xs = [b["mean_p"] for b in table if b["n"]]
            ys = [b["frac_intent"] for b in table if b["n"]]
            auc_text = "n/a" if auc is None else f"{auc:.3f}"
            ax.plot(xs, ys, "o-", color=color, label=f"{name}, AUC {auc_text}")
            axn.bar(
                [b["bin_lo"] + width * (k + 1) for b in table],
                [b["n"] for b in table],
                width=width,
                color=color,
            )
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_ylabel("observed fraction of intent windows")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
        axn.set_xlabel("predicted P(intent)")
        axn.set_ylabel("windows")
        axn.set_yscale("log")
        fig.tight_layout()
        fig.savefig(path, format="png", dpi=100)
    finally:
        plt.close(fig)
    return path
