"""The supervisor steps through a study: the real core over the simulated devices (in
process, ticking as fast as it can), its recorder writing into the study's index; the
session starts each planned trial with its condition and seed, the marks and attempts
land in the trial's planned row."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from gui_stub import StubGui
from waiting import wait_for

from app.runtime.local import InProcessRuntime
from app.runtime.recorder import ThreadRecorder, read_trial
from app.runtime.study_index import StudyIndex
from app.study.config import StudyConfig
from app.study.protocol import Condition
from app.study.supervisor import StudyPanel, StudySession
from app.system.build import build_core, build_devices, initial_params
from app.system.config import SystemConfig

pytestmark = pytest.mark.slow


def _core(task: str, seed: int, recorder=None):
    """The real core over the simulated devices, built as the system builds it."""
    cfg = SystemConfig()
    devices = build_devices(cfg, task=task, seed=seed)
    params = initial_params(cfg, task=task, mode="none", intent_adjusted=False)
    return build_core(devices, cfg, params=params, recorder=recorder)


@pytest.fixture()
def setup(tmp_path):
    cfg = StudyConfig(
        name="people",
        participants=("A1",),
        tasks=("cutting",),
        assistance=("none", "boundary"),
        intent_adjustment=(False,),
        trials_per_condition=1,
    )
    rec = ThreadRecorder(tmp_path, study=cfg.name)
    core = _core("cutting", 5, recorder=rec.sink)
    rt = InProcessRuntime(core, realtime=False)
    session = StudySession(cfg, rt, runs_dir=tmp_path, simulated=True)
    yield session, rt, tmp_path / "people"
    rt.close()
    rec.close()


def test_supervisor_runs_the_planned_trials_into_their_rows(setup):
    session, rt, folder = setup
    assert session.progress() == {"done": 0, "total": 2, "aborted": 0, "participants_done": 0}
    first = session.next_trial()
    started = session.start_next("supervisor")
    assert started["id"] == first["id"]
    wait_for(lambda: rt.snapshot().trial_state == "running")
    snap = rt.snapshot()
    assert snap.mode == first["assistance"] and snap.extra["scene_seed"] == first["seed"]
    assert "running: participant **A1**" in session.status_markdown(snap)
    with pytest.raises(RuntimeError, match="running"):
        session.start_next("supervisor")
    session.count_attempt("supervisor")
    session.count_attempt("supervisor")
    rt.wait_ticks(200)
    session.mark(True, "supervisor")
    wait_for(lambda: rt.snapshot().trial_state == "succeeded")
    wait_for(lambda: StudyIndex(folder).trial(first["id"])["complete"] == 1)
    row = StudyIndex(folder).trial(first["id"])
    assert row["outcome"] == "success" and row["success"] == 1
    assert row["attempts"] == 2 and row["time_s"] > 0.0
    assert row["participant"] == "A1" and row["position"] == 0
    traces = read_trial(folder / row["trace_dir"])
    assert len(traces["haptic"]) > 100 and len(traces["scene"]) > 3
    # the next planned trial, then an abort: stored as aborted (out of the statistics)
    second = session.next_trial()
    assert second["id"] != first["id"]
    session.start_next("supervisor")
    wait_for(lambda: rt.snapshot().trial_state == "running")
    assert rt.snapshot().mode == second["assistance"]
    rt.wait_ticks(100)
    session.abort("supervisor")
    wait_for(lambda: StudyIndex(folder).trial(second["id"])["complete"] == 1)
    assert StudyIndex(folder).trial(second["id"])["outcome"] == "aborted"
    assert session.progress()["done"] == 2 and session.next_trial() is None
    assert "the study is complete" in session.status_markdown(rt.snapshot())
    with pytest.raises(RuntimeError, match="complete"):
        session.start_next("supervisor")
    # the console's study panel writes the report and shows the same figures
    client = SimpleNamespace(client_id=1, gui=StubGui())
    supervisor = {"yes": False}
    panel = StudyPanel(client, session, lambda: supervisor["yes"])
    button = client.gui.by_label["Write and show report"]
    button.user_sets(True, client)
    assert "supervisor only" in panel.message.content and panel.report.content == ""
    supervisor["yes"] = True
    button.user_sets(True, client)
    assert (folder / "report" / "report.html").exists()
    assert "report written" in panel.message.content
    shown = panel.report.content
    assert shown.startswith("**SIMULATION**") and "1 trials analysed" in shown
    done = Condition("cutting", first["assistance"], False).label  # the trial not aborted
    assert f"| cutting | {done} | 1 |" in shown and "1 aborted" in shown


def test_next_trial_of_another_task_is_refused_with_a_hint(tmp_path):
    cfg = StudyConfig(name="other", participants=1, tasks=("grasping",), trials_per_condition=1)
    core = _core("cutting", 1)
    rt = InProcessRuntime(core, realtime=False)
    try:
        session = StudySession(cfg, rt, runs_dir=tmp_path, simulated=True)
        with pytest.raises(RuntimeError, match="--task grasping"):
            session.start_next("s")
    finally:
        rt.close()
