"""One study trial, run headless with a simulated operator, in whatever process runs it
(a local worker process or a Ray worker): a picklable :class:`TrialJob` in, a picklable
:class:`TrialOutcome` out. The result is the headless trial runner's
(:class:`app.sim.trial.TrialResult`); nothing here looks inside the simulation.
"""

from __future__ import annotations

import functools
import os
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.study.config import SystemRef

SECTIONS = ("controller", "gaze", "runtime", "sim")


@dataclass(frozen=True)
class TrialJob:
    """What a worker needs to run one trial. ``boundary_m_deg`` (S m, H m, theta deg)
    replaces the task's initial boundary (parameter sweeps); ``traces``: (runs folder,
    study) to record the trial's traces into, or None."""

    trial_id: int
    task: str
    assistance: str
    intent_adjusted: bool
    seed: int
    population_member: int
    system: SystemRef = field(default_factory=SystemRef)
    boundary_m_deg: tuple[float, float, float] | None = None
    max_sim_s: float | None = None
    traces: tuple[str, str] | None = None


@dataclass(frozen=True)
class TrialOutcome:
    """A trial's result as the study stores it (``outcome``: success | failure |
    aborted; aborted = the trial could not run to its end, with the error as reason)."""

    trial_id: int
    outcome: str
    success: bool
    time_s: float | None
    attempts: int | None
    failure_reason: str | None
    sim_time_s: float | None
    wall_s: float
    trace_dir: str | None = None
    rows_missing: dict[str, int] = field(default_factory=dict)


@functools.lru_cache(maxsize=8)
def trial_configs(system: SystemRef) -> dict[str, Any]:
    """The component configs the trials of a study run with, as keyword arguments of
    the headless trial runner. ``system.config``: a YAML file with top-level sections
    (controller, gaze, runtime, sim) or a folder with ``<section>.yaml`` files;
    ``system.set``: ``section.key=value`` overrides. A component neither file nor
    override names keeps the trial runner's own default."""
    from app.config.base import ConfigError, load_config, read_yaml
    from app.config.controller import ControllerConfig
    from app.gaze.config import GazeConfig
    from app.runtime.config import RuntimeConfig
    from app.sim.config import SimConfig, load_sim_config

    models = {
        "controller": ControllerConfig,
        "gaze": GazeConfig,
        "runtime": RuntimeConfig,
        "sim": SimConfig,
    }
    overrides: dict[str, list[str]] = {s: [] for s in SECTIONS}
    for text in system.set:
        section, _, rest = text.partition(".")
        if section not in SECTIONS or not rest:
            raise ConfigError(
                f"override {text!r}: expected section.key=value with section one of "
                f"{', '.join(SECTIONS)}"
            )
        overrides[section].append(rest)
    base = Path(system.config) if system.config else None
    if base is not None and not base.exists():
        raise ConfigError(f"{base}: no such system config file or folder")
    out: dict[str, Any] = {}
    file_sections = read_yaml(base) if base is not None and base.is_file() else {}
    for s in SECTIONS:
        path, section = None, None
        if base is not None and base.is_dir() and (base / f"{s}.yaml").exists():
            path = base / f"{s}.yaml"
        elif s in file_sections:
            path, section = base, s
        if s == "sim" and path is None:
            out["sim_config"] = load_sim_config(None, overrides[s])
        elif path is not None or overrides[s]:
            out[f"{s}_config"] = load_config(models[s], path, overrides[s], section=section)
    return out


def _controller_with_boundary(controller_config, task: str, boundary_m_deg):
    """The controller config with ``task``'s initial boundary replaced by ``boundary_m_deg``
    (the numbered set the task names is replaced, in this trial's copy only)."""
    from app.config.controller import ControllerConfig

    cfg = controller_config if controller_config is not None else ControllerConfig()
    data = cfg.model_dump(mode="python")
    s_m, h_m, theta_deg = boundary_m_deg
    key = data["tasks"][task]["parameter_set"]
    data["parameter_sets"][key] = {
        "bottom_radius_m": s_m,
        "height_m": h_m,
        "wall_angle_deg": theta_deg,
    }
    return ControllerConfig.model_validate(data)


def execute_trial(job: TrialJob) -> TrialOutcome:
    """Run ``job`` and return its outcome; an exception inside the trial is an aborted
    trial with the error as its reason (never a failure of the participant)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.sim.trial import run_trial

    wall0 = time.perf_counter()
    recorder = None
    trace_rel = None
    try:
        kwargs = dict(trial_configs(job.system))
        sim_cfg = kwargs["sim_config"]
        kwargs["sim_config"] = sim_cfg.model_copy(update={"participant": job.population_member})
        if job.boundary_m_deg is not None:
            kwargs["controller_config"] = _controller_with_boundary(
                kwargs.get("controller_config"), job.task, job.boundary_m_deg
            )
        if job.traces is not None:
            recorder, trace_rel = _trace_recorder(job)
            kwargs["recorder"] = recorder.sink
        result = run_trial(
            task=job.task,
            assist=job.assistance,
            intent_adjusted=job.intent_adjusted,
            seed=job.seed,
            max_sim_s=job.max_sim_s,
            **kwargs,
        )
    except Exception as exc:  # noqa: BLE001 - recorded as an aborted trial, with its reason
        if recorder is not None:
            recorder.close()
        last = traceback.extract_tb(exc.__traceback__)[-1:]
        where = f" at {last[0].filename}:{last[0].lineno}" if last else ""
        return TrialOutcome(
            trial_id=job.trial_id,
            outcome="aborted",
            success=False,
            time_s=None,
            attempts=None,
            failure_reason=f"error: {type(exc).__name__}: {exc}{where}"[:500],
            sim_time_s=None,
            wall_s=round(time.perf_counter() - wall0, 3),
        )
    missing: dict[str, int] = {}
    if recorder is not None:
        recorder.close()
        missing = {k: int(v) for k, v in recorder.sink.dropped_rows_by_stream.items()}
    return TrialOutcome(
        trial_id=job.trial_id,
        outcome="success" if result.success else "failure",
        success=bool(result.success),
        time_s=float(result.time_s),
        attempts=int(result.attempts),
        failure_reason=result.failure_reason,
        sim_time_s=float(result.sim_time_s),
        wall_s=round(time.perf_counter() - wall0, 3),
        trace_dir=trace_rel,
        rows_missing=missing,
    )


def _trace_recorder(job: TrialJob):
    """A lossless headless recorder writing this planned trial's traces (not the index:
    the runner owns the row) into a fresh trace folder."""
    from app.runtime.recorder import ThreadRecorder
    from app.runtime.study_index import study_dir, trace_dir_name

    runs_dir, study = job.traces
    rel = trace_dir_name(job.trial_id)
    folder = study_dir(runs_dir, study) / rel
    if folder.exists():  # a rerun of a trial a kill left incomplete: its old traces go
        shutil.rmtree(folder)
    rec = ThreadRecorder(
        runs_dir, study=study, lossless=True, index=False, planned_trial_id=job.trial_id
    )
    return rec, rel
