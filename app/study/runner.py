"""Running a study's planned trials: the study's folder and index, resumable, on N local
processes or a Ray cluster, with a progress bar.

The index (``runs/<study>/study.sqlite``) is written by this process only: before a
trial goes to a worker its row gets ``started_at`` (``complete`` 0); when its outcome
comes back the row gets the result and ``complete`` 1. A rerun skips complete rows, so
a kill (of this process or a worker) loses at most the trials in flight, which stay
``complete = 0`` and run again. At most ``2 x workers`` trials are in flight at once.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.config.base import ConfigError
from app.runtime.study_index import LOSS_STREAMS, StudyIndex, study_dir, utc_now_iso
from app.study.execute import TrialJob, TrialOutcome, execute_trial

_RESULT_COLUMNS = (
    "success",
    "outcome",
    "time_s",
    "attempts",
    "failure_reason",
    "sim_time_s",
    "wall_s",
    "finished_at",
    "trace_dir",
)


@dataclass(frozen=True)
class RunSummary:
    folder: Path
    planned: int
    done_before: int
    ran: int
    interrupted: bool


def open_study(
    runs_dir: str | Path, name: str, *, protocol: dict[str, Any], simulated: bool
) -> StudyIndex:
    """The study's index, created on first use. A study folder keeps the protocol it
    was made with: resuming it with another protocol (or people instead of simulated
    operators) is refused, so one study's trials never mix two protocols."""
    index = StudyIndex(study_dir(runs_dir, name), study=name)
    stored = index.meta("protocol")
    stored_sim = index.meta("simulated")
    canonical = json.loads(json.dumps(protocol))
    if stored is None:
        index.set_meta("protocol", canonical)
        index.set_meta("simulated", bool(simulated))
    elif stored != canonical or bool(stored_sim) != bool(simulated):
        index.close()
        changed = sorted(
            k for k in set(stored) | set(canonical) if stored.get(k) != canonical.get(k)
        )
        what = ", ".join(changed) if changed else "simulated"
        raise ConfigError(
            f"{study_dir(runs_dir, name)} holds study {name!r} made with another protocol "
            f"(differs in: {what}); give the study a new name to run this one"
        )
    return index


def ensure_planned(index: StudyIndex, rows: Sequence[dict[str, Any]]) -> list[dict]:
    """Insert each planned row not yet in the index (matched by its key columns); the
    index's rows for ``rows``, in the same order."""
    out = []
    for row in rows:
        key = {
            k: row[k]
            for k in (
                "participant",
                "task",
                "assistance",
                "intent_adjusted",
                "trial_index",
                "parameter_set",
            )
        }
        found = index.find_trial(**key)
        if found is None:
            trial_id = index.insert_trial(**row, complete=0)
            found = index.trial(trial_id)
        out.append(found)
    return out


def store_outcome(index: StudyIndex, o: TrialOutcome) -> None:
    cols: dict[str, Any] = {
        "success": int(o.success),
        "outcome": o.outcome,
        "time_s": o.time_s,
        "attempts": o.attempts,
        "failure_reason": o.failure_reason,
        "sim_time_s": o.sim_time_s,
        "wall_s": o.wall_s,
        "finished_at": utc_now_iso(),
        "trace_dir": o.trace_dir,
    }
    assert set(cols) == set(_RESULT_COLUMNS)
    # the recorder's words for the trial's loss, per stream rows and seconds (NULL: not
    # recorded); a trial with lost data is not complete (SPEC 8): a rerun runs it again
    for s in LOSS_STREAMS:
        cols[f"{s}_rows_missing"] = o.loss_columns.get(f"{s}_rows_missing")
        cols[f"{s}_seconds_missing"] = o.loss_columns.get(f"{s}_seconds_missing")
    cols["recording_error"] = o.recording_error
    cols["complete"] = int(o.recording_error is None)
    index.update_trial(o.trial_id, **cols)


def run_planned(
    index: StudyIndex,
    rows: Sequence[dict[str, Any]],
    make_job: Callable[[dict[str, Any]], TrialJob],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
    label: str = "trials",
) -> RunSummary:
    """Run every row of ``rows`` (index rows) that is not complete; see module docstring."""
    if workers < 1:
        raise ValueError(f"workers = {workers}: at least 1")
    todo = [r for r in rows if not r["complete"]]
    done_before = len(rows) - len(todo)
    bar = _progress_bar(len(rows), done_before, label, enabled=progress)
    ran = 0
    interrupted = False
    jobs = (make_job(r) for r in todo)
    try:
        if ray_address is not None:
            results = _run_ray(jobs, index, ray_address, max_in_flight=2 * workers)
        elif workers == 1:
            results = _run_inline(jobs, index)
        else:
            results = _run_pool(jobs, index, workers)
        for outcome in results:
            store_outcome(index, outcome)
            ran += 1
            bar.update(1)
            if outcome.outcome == "aborted":
                bar.write(f"trial {outcome.trial_id} aborted: {outcome.failure_reason}")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    return RunSummary(index.folder, len(rows), done_before, ran, interrupted)


def _mark_started(index: StudyIndex, job: TrialJob) -> None:
    index.update_trial(job.trial_id, started_at=utc_now_iso(), complete=0, outcome=None)


def _run_inline(jobs: Iterator[TrialJob], index: StudyIndex) -> Iterator[TrialOutcome]:
    for job in jobs:
        _mark_started(index, job)
        yield execute_trial(job)


def _worker_init() -> None:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _run_pool(jobs: Iterator[TrialJob], index: StudyIndex, workers: int) -> Iterator[TrialOutcome]:
    import multiprocessing as mp

    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_worker_init
    )
    in_flight: set = set()
    pending = iter(jobs)

    def fill() -> None:
        while len(in_flight) < 2 * workers:
            job = next(pending, None)
            if job is None:
                return
            _mark_started(index, job)
            in_flight.add(pool.submit(execute_trial, job))

    finished = False
    try:
        fill()
        while in_flight:
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for f in done:
                in_flight.discard(f)
                yield f.result()
            fill()
        finished = True
    finally:
        # all done: the idle workers exit and are reaped before the run returns (their
        # CPU time is then the caller's children's); stopped early: nothing waits
        pool.shutdown(wait=finished, cancel_futures=not finished)


def _run_ray(
    jobs: Iterator[TrialJob], index: StudyIndex, address: str, *, max_in_flight: int
) -> Iterator[TrialOutcome]:
    from app.study.distributed import ray_executor

    yield from ray_executor(
        jobs, address, max_in_flight, on_submit=lambda j: _mark_started(index, j)
    )


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def write(self, text: str) -> None:
        print(text, file=sys.stderr)

    def close(self) -> None:
        pass


def _progress_bar(total: int, initial: int, label: str, *, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="trial",
        desc=label,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.1,
    )
