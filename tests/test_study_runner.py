"""The study runner on real simulated trials: storage, resume after a kill -9, N worker
processes and a local Ray instance give the same results for the same seeds."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.cli import main
from app.runtime.recorder import read_trial
from app.runtime.study_index import StudyIndex

pytestmark = pytest.mark.slow

# 1 participant x 5 grasping conditions x 2 trials = 10 trials of 3 s simulated each
SMALL = [
    "name=small",
    "participants=1",
    "tasks=[grasping]",
    "trials_per_condition=2",
    "simulated.max_sim_s=3.0",
]
RESULT = ("outcome", "success", "time_s", "attempts", "failure_reason", "sim_time_s")


def _run_cli(runs: Path, *extra: str, sets=SMALL) -> subprocess.Popen:
    args = [sys.executable, "-m", "app", "study", "run", "configs/study.yaml", "--simulated"]
    args += ["--runs-dir", str(runs), "--no-progress", *extra]
    for s in sets:
        args += ["--set", s]
    env = dict(os.environ, MUJOCO_GL="egl", PYOPENGL_PLATFORM="egl")
    return subprocess.Popen(
        args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip


def _results(folder: Path) -> dict:
    with StudyIndex(folder) as idx:
        rows = idx.trials()
    key = ("participant", "task", "assistance", "intent_adjusted", "trial_index")
    return {tuple(r[k] for k in key): tuple(r[k] for k in RESULT) for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small study run in this process with one worker (no traces)."""
    runs = tmp_path_factory.mktemp("ref")
    sets = [f"--set={s}" for s in SMALL] + ["--set=record_traces=false"]
    assert main(["study", "run", "configs/study.yaml", "--simulated", "--no-progress",
                 "--runs-dir", str(runs), *sets]) == 0  # fmt: skip
    return _results(runs / "small")


def test_study_rows_are_stored_whole(reference, tmp_path):
    assert len(reference) == 10
    assert all(v[0] in ("success", "failure") for v in reference.values())
    runs = tmp_path / "runs"
    p = _run_cli(runs, "--workers", "1")
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    with StudyIndex(runs / "small") as idx:
        rows = idx.trials()
        assert idx.meta("simulated") is True and idx.meta("protocol")["name"] == "small"
    assert [r["position"] for r in rows] == list(range(10))
    for r in rows:
        assert r["complete"] == 1 and r["simulated"] == 1 and r["study"] == "small"
        assert 0 <= r["seed"] < 2**31 and r["population_member"] is not None
        assert r["started_at"] <= r["finished_at"]
        # the recorder's loss columns, rows and seconds per stream (measured: 0, not NULL)
        for s in ("haptic", "gaze", "robot", "scene"):
            assert r[f"{s}_rows_missing"] == 0 and r[f"{s}_seconds_missing"] == 0.0, (s, r)
        assert r["recording_error"] is None
        assert r["trace_dir"] == f"trials/{r['id']:06d}"
        haptic = read_trial(runs / "small" / r["trace_dir"])["haptic"]
        assert 2500 <= len(haptic) <= 3100  # ~1 kHz over the 3 s trial
    p = _run_cli(runs, "--workers", "1")
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0 and "0 trial(s) run now, 10 were already complete" in out
    # another protocol in the same folder is refused, nothing mixed
    p = _run_cli(runs, sets=[*SMALL, "trials_per_condition=3"])
    out, err = p.communicate(timeout=600)
    assert p.returncode == 2 and "another protocol" in err and "trials_per_condition" in err


def test_resume_after_kill_loses_only_trials_in_flight(reference, tmp_path):
    runs = tmp_path / "runs"
    p = _run_cli(runs, "--workers", "2")
    db = runs / "small" / "study.sqlite"
    try:
        deadline = time.monotonic() + 300
        done = 0
        while time.monotonic() < deadline and done < 3:
            time.sleep(0.2)
            if db.exists():
                with StudyIndex(runs / "small") as idx:
                    done = sum(r["complete"] for r in idx.trials())
        assert done >= 3, p.stderr.read() if p.poll() is not None else "too slow"
    finally:
        os.killpg(p.pid, signal.SIGKILL)  # the runner and its worker processes
        p.wait(timeout=30)
    with StudyIndex(runs / "small") as idx:
        rows = idx.trials()
    complete = [r for r in rows if r["complete"]]
    in_flight = [r for r in rows if r["started_at"] and not r["complete"]]
    assert len(complete) >= 3 and len(complete) < 10
    assert len(in_flight) <= 4  # at most 2 x workers were handed out
    assert all(r["outcome"] is None for r in in_flight)  # marked incomplete, no result
    finished = {r["id"]: r["finished_at"] for r in complete}
    p = _run_cli(runs, "--workers", "2")
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert f"{10 - len(complete)} trial(s) run now, {len(complete)} were already complete" in out
    with StudyIndex(runs / "small") as idx:
        rows = idx.trials()
    assert all(r["complete"] for r in rows)
    assert all(finished[r["id"]] == r["finished_at"] for r in rows if r["id"] in finished)
    # two workers, a kill and a resume: the same results as one uninterrupted worker
    assert _results(runs / "small") == reference


def test_ray_local_equals_local_run(reference, tmp_path):
    pytest.importorskip("ray")
    runs = tmp_path / "runs"
    p = _run_cli(runs, "--ray", "local", "--workers", "2", sets=[*SMALL, "record_traces=false"])
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert _results(runs / "small") == reference
