"""The boundary-parameter study (SPEC 6) with simulated operators: the safety boundary
with fixed parameters (no intent adjustment) for each candidate set (theta, H, S), each
set run by the same simulated operators on the same scenes (operator i's trial k has
the same scene seed under every set), so the sets differ only in the boundary.

``paper``: the paper's 8 sets, with the paper's measured failure rates of its people
beside the simulated ones. ``grid``: a grid over the ranges (S 1-7 cm, H 0-15 cm,
theta 5-85 deg) and the set with the lowest failure rate, with its 95 % interval and
the sets a N-1 chi-square test cannot tell from it (p >= 0.05).

Stored like any study: ``runs/<name>/study.sqlite``, one row per trial, the set in
``parameter_set`` and its values in ``bottom_radius_m, height_m, wall_angle_deg``.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from app.runtime.study_index import StudyIndex
from app.study import stats
from app.study.config import SystemRef
from app.study.execute import TrialJob
from app.study.protocol import derived_seed, population_member
from app.study.runner import RunSummary, ensure_planned, open_study, run_planned

# SPEC 6: the paper's people, failure rate in % per set: (cutting, grasping)
PAPER_PEOPLE_FAILURE_PCT: dict[int, tuple[int, int]] = {
    1: (64, 65),
    2: (50, 42),
    3: (64, 58),
    4: (64, 73),
    5: (71, 38),
    6: (50, 65),
    7: (50, 48),
    8: (57, 44),
}
GRID_THETA_DEG = (20.0, 40.0, 60.0, 80.0)
GRID_H_CM = (5.0, 10.0, 15.0)
GRID_S_CM = (2.0, 4.0, 6.0)


def paper_sets() -> dict[str, tuple[float, float, float]]:
    """The paper's 8 sets as label -> (S m, H m, theta deg), from the controller config."""
    from app.config.controller import PAPER_SETS

    return {
        str(k): (b.bottom_radius_m, b.height_m, b.wall_angle_deg) for k, b in PAPER_SETS.items()
    }


def grid_sets(
    theta_deg=GRID_THETA_DEG, h_cm=GRID_H_CM, s_cm=GRID_S_CM
) -> dict[str, tuple[float, float, float]]:
    """A grid over the ranges as label -> (S m, H m, theta deg)."""
    out = {}
    for th, h, s in itertools.product(theta_deg, h_cm, s_cm):
        out[f"t{th:g}-H{h:g}-S{s:g}"] = (round(s / 100.0, 6), round(h / 100.0, 6), float(th))
    return out


def sweep_rows(
    task: str,
    sets: dict[str, tuple[float, float, float]],
    *,
    operators: int,
    trials: int,
    seed: int,
    population_seed: int,
) -> list[dict[str, Any]]:
    rows = []
    position = 0
    for label, (s_m, h_m, theta) in sets.items():
        for op in range(operators):
            for k in range(trials):
                rows.append(
                    {
                        "participant": f"S{op + 1:02d}",
                        "task": task,
                        "assistance": "boundary",
                        "intent_adjusted": 0,
                        "trial_index": k,
                        "parameter_set": label,
                        "position": position,
                        # the same scene for operator op's trial k under every set
                        "seed": derived_seed(seed, op, k, 0x5EE9),
                        "population_member": population_member(population_seed, op),
                        "bottom_radius_m": s_m,
                        "height_m": h_m,
                        "wall_angle_deg": theta,
                        "simulated": 1,
                    }
                )
                position += 1
    return rows


def run_sweep(
    task: str,
    *,
    sets: str = "paper",
    operators: int = 20,
    trials: int = 3,
    runs_dir: str | Path = "runs",
    name: str | None = None,
    seed: int = 0,
    population_seed: int = 0,
    workers: int = 1,
    ray_address: str | None = None,
    system: SystemRef | None = None,
    max_sim_s: float | None = None,
    progress: bool = True,
) -> RunSummary:
    """Run (or resume) the sweep; its folder is ``runs_dir/name``."""
    if task not in ("cutting", "grasping"):
        raise ValueError(f"task {task!r}: cutting or grasping")
    if operators < 1 or trials < 1:
        raise ValueError("operators and trials must be >= 1")
    candidates = paper_sets() if sets == "paper" else grid_sets()
    name = name or f"sweep-{task}-{sets}"
    system = system or SystemRef()
    protocol = {
        "kind": "boundary_sweep",
        "task": task,
        "sets": sets,
        "candidates": candidates,
        "operators": operators,
        "trials": trials,
        "seed": seed,
        "population_seed": population_seed,
        "system": system.model_dump(mode="json"),
        "max_sim_s": max_sim_s,
    }
    index = open_study(runs_dir, name, protocol=protocol, simulated=True)
    try:
        rows = ensure_planned(
            index,
            sweep_rows(
                task,
                candidates,
                operators=operators,
                trials=trials,
                seed=seed,
                population_seed=population_seed,
            ),
        )

        def make_job(row: dict[str, Any]) -> TrialJob:
            return TrialJob(
                trial_id=row["id"],
                task=row["task"],
                assistance="boundary",
                intent_adjusted=False,
                seed=row["seed"],
                population_member=row["population_member"],
                system=system,
                boundary_m_deg=(row["bottom_radius_m"], row["height_m"], row["wall_angle_deg"]),
                max_sim_s=max_sim_s,
            )

        return run_planned(
            index,
            rows,
            make_job,
            workers=workers,
            ray_address=ray_address,
            progress=progress,
            label=f"SIMULATION {name}",
        )
    finally:
        index.close()


def sweep_table(folder: str | Path) -> dict[str, Any]:
    """Failure rate per set over the complete, not aborted trials, with the Laplace
    estimate and 95 % Agresti-Coull interval; the paper's people beside (paper sets);
    the recommended set (lowest Laplace failure estimate) and the sets not
    distinguishable from it."""
    with StudyIndex(folder) as index:
        protocol = index.meta("protocol") or {}
        rows = index.trials()
    task = protocol.get("task")
    candidates = protocol.get("candidates", {})
    out_sets = []
    for label, (s_m, h_m, theta) in candidates.items():
        mine = [
            r
            for r in rows
            if r["parameter_set"] == label
            and r["complete"]
            and r["outcome"] in ("success", "failure")
        ]
        n = len(mine)
        failures = sum(1 for r in mine if r["outcome"] == "failure")
        est = stats.laplace_success(failures, n)
        paper = PAPER_PEOPLE_FAILURE_PCT.get(int(label)) if label.isdigit() else None
        people = None if paper is None else paper[0 if task == "cutting" else 1]
        out_sets.append(
            {
                "set": label,
                "wall_angle_deg": theta,
                "height_cm": round(h_m * 100.0, 3),
                "bottom_radius_cm": round(s_m * 100.0, 3),
                "n": n,
                "failures": failures,
                "failure_pct": None if n == 0 else 100.0 * failures / n,
                "failure_laplace": est.as_dict(),
                "aborted": sum(
                    1
                    for r in rows
                    if r["parameter_set"] == label and r["complete"] and r["outcome"] == "aborted"
                ),
                "paper_people_failure_pct": people,
            }
        )
    ranked = [s for s in out_sets if s["n"] > 0]
    best = min(ranked, key=lambda s: s["failure_laplace"]["estimate"], default=None)
    recommendation = None
    if best is not None:
        alike = []
        for s in ranked:
            if s is best:
                continue
            t = stats.n_minus_one_chi_square(best["failures"], best["n"], s["failures"], s["n"])
            if t.p is None or t.p >= 0.05:
                alike.append(s["set"])
        recommendation = {
            "set": best["set"],
            "wall_angle_deg": best["wall_angle_deg"],
            "height_cm": best["height_cm"],
            "bottom_radius_cm": best["bottom_radius_cm"],
            "failure_laplace": best["failure_laplace"],
            "not_distinguishable_from": alike,
        }
    return {
        "label": "SIMULATION",
        "task": task,
        "sets_kind": protocol.get("sets"),
        "operators": protocol.get("operators"),
        "trials_per_operator": protocol.get("trials"),
        "sets": out_sets,
        "recommended": recommendation,
        "note": "failure rates of simulated operators (SIMULATION); "
        "paper_people_failure_pct: the paper's people (SPEC 6), not simulated",
    }


def sweep_text(table: dict[str, Any]) -> str:
    lines = [
        f"SIMULATION boundary-parameter sweep, {table['task']}: {table['operators']} simulated "
        f"operators x {table['trials_per_operator']} trials per set "
        "(boundary, no intent adjustment)",
        f"{'set':<16} {'theta':>6} {'H cm':>5} {'S cm':>5} {'n':>4} {'fail %':>7} "
        f"{'Laplace % [95% CI]':<22} {'paper people fail %':>20}",
    ]
    for s in table["sets"]:
        f = s["failure_laplace"]
        ci = (
            "-"
            if f["estimate"] is None
            else f"{100 * f['estimate']:.0f} [{100 * (f['low'] or 0):.0f}, "
            f"{100 * (f['high'] or 0):.0f}]"
        )
        pct = "-" if s["failure_pct"] is None else f"{s['failure_pct']:.0f}"
        people = "-" if s["paper_people_failure_pct"] is None else s["paper_people_failure_pct"]
        lines.append(
            f"{s['set']:<16} {s['wall_angle_deg']:>6g} {s['height_cm']:>5g} "
            f"{s['bottom_radius_cm']:>5g} {s['n']:>4} {pct:>7} {ci:<22} {people!s:>20}"
        )
    rec = table["recommended"]
    if rec is not None:
        f = rec["failure_laplace"]
        lines.append(
            f"recommended (lowest simulated failure): set {rec['set']} (theta "
            f"{rec['wall_angle_deg']:g} deg, H {rec['height_cm']:g} cm, S "
            f"{rec['bottom_radius_cm']:g} cm), failure {100 * f['estimate']:.0f} % "
            f"[{100 * (f['low'] or 0):.0f}, {100 * (f['high'] or 0):.0f}]; not "
            f"distinguishable from it (N-1 chi-square p >= 0.05): "
            f"{', '.join(rec['not_distinguishable_from']) or 'none'}"
        )
    lines.append("paper people fail %: the paper's human participants (SPEC 6), not SIMULATION")
    return "\n".join(lines)
