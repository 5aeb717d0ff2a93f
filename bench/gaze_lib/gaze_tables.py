"""The text tables of ``bench/gaze_detectors.py`` (its output without ``--json``): one
table per real-data condition and per simulated data set, detectors by kappa, best first;
then our filter's throughput and the run's wall time. Reads the result dict that
``--json`` prints; computes nothing."""

from __future__ import annotations


def print_tables(result: dict) -> None:
    """Every table of ``result`` (the benchmark's result dict: ``real``, ``simulated``,
    ``ours_throughput`` where they were run, and ``wall_s``)."""
    if "real" in result:
        rep = ", ".join(result["real"]["report_recordings"])
        for cond, c in result["real"]["conditions"].items():
            _print_table(f"real {cond} (EyeLink 1000, pooled over {rep})", c["detectors"],
                         "kappa_pooled")  # fmt: skip
    if "simulated" in result:
        for ds, d in result["simulated"]["datasets"].items():
            _print_table(f"{ds} (simulation, {d['samples']} samples)", d["detectors"], "kappa_mean")
    if "ours_throughput" in result:
        print(f"ours, throughput: {result['ours_throughput']}")
    print(f"wall {result['wall_s']} s")


def _print_table(title: str, per: dict, key: str) -> None:
    print(title)
    for name, r in sorted(per.items(), key=lambda kv: -kv[1].get(key, -9)):
        if "error" in r:
            print(f"  {name:20s} error: {r['error'][:90]}")
            continue
        extra = ""
        if "kappa_no_pso_pooled" in r:
            e = r["events"]
            on, off = e["onset_error_median_ms"], e["offset_error_median_ms"]
            extra = (
                f"  no-PSO {r['kappa_no_pso_pooled']:.3f}"
                f"  fixations {e['fixations_detected']}/{e['fixations_human']}"
                f"  median {e['median_duration_detected_ms']:.0f}"
                f"/{e['median_duration_human_ms']:.0f} ms  on/off {on:+.0f}/{off:+.0f} ms"
            )
        print(f"  {name:20s} kappa {r[key]:.3f}{extra}")
