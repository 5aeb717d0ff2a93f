"""A study from its config: the planned rows of its index and its simulated run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.runtime.study_index import StudyIndex
from app.study.config import StudyConfig
from app.study.execute import TrialJob, system_config
from app.study.protocol import schedule
from app.study.runner import RunSummary, ensure_planned, open_study, run_planned


def planned_rows(cfg: StudyConfig, *, simulated: bool) -> list[dict[str, Any]]:
    """The index rows of every planned trial, in schedule order (not yet run)."""
    controller = system_config(cfg.system).controller
    rows = []
    for p in schedule(cfg):
        c = p.condition
        b = controller.task_boundary(c.task)
        rows.append(
            {
                "participant": p.participant,
                "task": c.task,
                "assistance": c.assistance,
                "intent_adjusted": int(c.intent_adjusted),
                "trial_index": p.trial_index,
                "parameter_set": "",
                "position": p.position,
                "seed": p.seed,
                "population_member": p.population_member if simulated else None,
                "bottom_radius_m": b.bottom_radius_m,
                "height_m": b.height_m,
                "wall_angle_deg": b.wall_angle_deg,
                "simulated": int(simulated),
            }
        )
    return rows


def open_study_index(cfg: StudyConfig, runs_dir: str | Path, *, simulated: bool) -> StudyIndex:
    """The study's index with every planned trial in it (created on first use)."""
    protocol = cfg.model_dump(mode="json")
    index = open_study(runs_dir, cfg.name, protocol=protocol, simulated=simulated)
    ensure_planned(index, planned_rows(cfg, simulated=simulated))
    return index


def run_simulated_study(
    cfg: StudyConfig,
    *,
    runs_dir: str | Path = "runs",
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
) -> RunSummary:
    """Run (or resume) the study headless, each participant a simulated operator."""
    index = open_study_index(cfg, runs_dir, simulated=True)
    try:
        rows = ensure_planned(index, planned_rows(cfg, simulated=True))
        traces = (str(runs_dir), cfg.name) if cfg.record_traces else None

        def make_job(row: dict[str, Any]) -> TrialJob:
            return TrialJob(
                trial_id=row["id"],
                task=row["task"],
                assistance=row["assistance"],
                intent_adjusted=bool(row["intent_adjusted"]),
                seed=row["seed"],
                population_member=row["population_member"],
                system=cfg.system,
                max_sim_s=cfg.simulated.max_sim_s,
                traces=traces,
            )

        return run_planned(
            index,
            rows,
            make_job,
            workers=workers,
            ray_address=ray_address,
            progress=progress,
            label=f"SIMULATION {cfg.name}",
        )
    finally:
        index.close()
