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

from app.runtime.recording_loss import loss_columns
from app.study.config import SystemRef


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
    # the recording's loss as the recorder writes it into a row (per stream
    # ``<stream>_rows_missing`` and ``<stream>_seconds_missing``; empty: not recorded)
    loss_columns: dict[str, int | float] = field(default_factory=dict)
    recording_error: str | None = None


@functools.lru_cache(maxsize=8)
def system_config(system: SystemRef):
    """The system config the trials of a study run with: ``system.config`` (a folder
    like ``configs/``, or one YAML file with sections; None: the embedded defaults) and
    the ``section.key=value`` overrides ``system.set`` (see app.system.config)."""
    from app.system.config import load_system_config

    return load_system_config(system.config, system.set)


def _controller_with_boundary(controller_config, task: str, boundary_m_deg):
    """The controller config with ``task``'s initial boundary replaced by ``boundary_m_deg``
    (the numbered set the task names is replaced, in this trial's copy only)."""
    from app.config.controller import ControllerConfig

    data = controller_config.model_dump(mode="python")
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
    from app.system.trial import run_trial

    wall0 = time.perf_counter()
    recorder = None
    trace_rel = None
    try:
        cfg = system_config(job.system)
        if job.boundary_m_deg is not None:
            controller = _controller_with_boundary(cfg.controller, job.task, job.boundary_m_deg)
            cfg = cfg.model_copy(update={"controller": controller})
        if job.traces is not None:
            recorder, trace_rel = _trace_recorder(job)
        result = run_trial(
            cfg,
            task=job.task,
            assist=job.assistance,
            intent_adjusted=job.intent_adjusted,
            seed=job.seed,
            participant=job.population_member,
            max_sim_s=job.max_sim_s,
            recorder=None if recorder is None else recorder.sink,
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
    loss: dict[str, int | float] = {}
    recording_error = None
    if recorder is not None:
        recorder.close()
        if recorder.writer.last_trial_loss is not None:
            loss = loss_columns(recorder.writer.last_trial_loss)
        recording_error = recorder.writer.last_trial_error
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
        loss_columns=loss,
        recording_error=recording_error,
    )


def _trace_recorder(job: TrialJob):
    """A lossless headless recorder writing this planned trial's traces (not the index:
    the runner owns the row) into a fresh trace folder."""
    from app.runtime.core import SCENE_RECORD_PERIOD_S
    from app.runtime.recorder import ThreadRecorder
    from app.runtime.recorder_process import recorder_rates
    from app.runtime.study_index import study_dir, trace_dir_name

    runs_dir, study = job.traces
    rel = trace_dir_name(job.trial_id)
    folder = study_dir(runs_dir, study) / rel
    if folder.exists():  # a rerun of a trial a kill left incomplete: its old traces go
        shutil.rmtree(folder)
    # the nominal rates the live recorder checks for holes, so a row says the same here
    rates = recorder_rates(system_config(job.system).runtime, scene_hz=1.0 / SCENE_RECORD_PERIOD_S)
    rec = ThreadRecorder(
        runs_dir,
        study=study,
        lossless=True,
        index=False,
        planned_trial_id=job.trial_id,
        rates_hz=rates,
    )
    return rec, rel
