"""A dead core process is visible and recoverable; children die with their parent.

Real spawned processes with fake devices. ``kill -9`` tests poll with generous
deadlines (the machine is shared and loaded); no timing is asserted (the latencies are
measured by ``bench/core_restart.py``)."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from waiting import wait_for

from app.runtime.api import CoreUnavailable, EStop, Rearm, StartTrial, StopTrial
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core
from app.runtime.fakes import (
    FakeAssist,
    FakeGazePipeline,
    fake_core_factory,
    fake_device_factory,
)
from app.runtime.local import InProcessRuntime
from app.runtime.process import start_runtime
from app.runtime.study_index import StudyIndex, study_dir
from app.server.http_api import create_app

pytestmark = pytest.mark.slow
NO_RT = {"realtime": {"priority_enabled": False}}
ZERO3 = (0.0, 0.0, 0.0)


def gone(pid: int) -> bool:
    """No such process, or a zombie (nobody left to reap it in a container)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return True
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


def test_killed_core_is_shown_dead_refuses_writes_aborts_the_trial_and_restarts(tmp_path):
    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(**NO_RT),
        record=True,
        recording_dir=str(tmp_path),
    )
    try:
        assert h.snapshot().extra["core"] == {
            "alive": True,
            "exit_code": None,
            "restarts": 0,
            "reason": None,
        }
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running", what="trial running")
        n0 = h.ticks()
        wait_for(lambda: h.ticks() > n0 + 200, what="ticks")
        old_pid = h.core_pid
        os.kill(old_pid, signal.SIGKILL)
        s = wait_for(lambda: (x := h.snapshot()).extra["core"]["alive"] is False and x)
        assert s.trial_state == "aborted" and s.estop and s.force_device_n == ZERO3
        # seen as soon as Linux begins ending it; the exit code once it is reaped
        s = wait_for(lambda: (x := h.snapshot()).extra["core"]["exit_code"] is not None and x)
        assert s.extra["core"] == {
            "alive": False,
            "exit_code": -9,
            "restarts": 0,
            "reason": "killed by SIGKILL",
        }
        assert s.trial_state == "aborted" and s.estop
        assert s.faults[0] == "core process died: killed by SIGKILL"
        assert s.failure_reason == "core process died: killed by SIGKILL"
        assert s.force_device_n == ZERO3 and s.force_average_n == 0.0
        assert all(lp.measured_hz == 0.0 for lp in s.loops)  # nothing runs
        with pytest.raises(CoreUnavailable, match="killed by SIGKILL"):
            h.submit(EStop(who="t"))
        # the trial's row in the study index: aborted, with the reason
        folder = study_dir(tmp_path, "default")

        def aborted_row():
            with StudyIndex(folder) as idx:
                rows = idx.trials("outcome = 'aborted'")
            return rows[0] if rows else None

        row = wait_for(aborted_row, what="aborted row in the index")
        assert row["failure_reason"] == "core process died: killed by SIGKILL"
        assert row["success"] == 0 and row["complete"] == 0

        h.restart()
        s = h.snapshot()
        assert h.core_pid != old_pid and h.core_alive and h.recorder_alive
        assert s.extra["core"]["alive"] and s.extra["core"]["restarts"] == 1
        assert s.estop and s.force_device_n == ZERO3  # back e-stopped
        assert not any(f.startswith("core process died") for f in s.faults)
        h.submit(Rearm(who="t"))
        wait_for(lambda: not h.snapshot().estop, what="re-armed")
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running", what="new trial")
        h.submit(StopTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "stopped", what="stopped")
    finally:
        h.close()
    with StudyIndex(study_dir(tmp_path, "default")) as idx:
        rows = idx.trials()
    assert len(rows) == 2 and rows[0]["outcome"] == "aborted" and rows[1]["complete"] == 1


def test_restart_of_a_running_core_comes_back_estopped():
    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(**NO_RT),
        record=False,
    )
    try:
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running", what="trial 1 running")
        assert h.snapshot().trial_number == 1
        old = h.core_pid
        h.restart()
        s = h.snapshot()
        assert h.core_pid != old and s.estop and s.extra["core"]["restarts"] == 1
        n0 = h.ticks()
        wait_for(lambda: h.ticks() > n0 + 50, what="new core ticks")
        # not recording: the numbers still go on from the dead core's, never from 1
        h.submit(Rearm(who="t"))
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running", what="trial 2 running")
        assert h.snapshot().trial_number == 2
    finally:
        h.close()
    assert not h.core_alive


CONSOLE = textwrap.dedent(
    """
    import json, sys, time
    from app.runtime.config import RuntimeConfig
    from app.runtime.fakes import fake_core_factory, fake_device_factory
    from app.runtime.process import start_runtime

    if __name__ == "__main__":
        h = start_runtime(
            device_factory=fake_device_factory,
            core_factory=fake_core_factory,
            runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
            record=True,
            recording_dir=sys.argv[1],
        )
        info = {"core": h.core_pid, "recorder": h.recorder_pid, "shm": h.shm_name}
        print(json.dumps(info), flush=True)
        time.sleep(300)
    """
)


def test_kill_9_of_the_console_ends_its_children_and_frees_shared_memory(tmp_path):
    script = tmp_path / "console_stand_in.py"
    script.write_text(CONSOLE)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    p = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "runs")],
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )
    try:
        ready, _, _ = select.select([p.stdout], [], [], 120.0)
        assert ready, "the stand-in console did not start its runtime"
        info = json.loads(p.stdout.readline())
        shm = Path("/dev/shm") / info["shm"].lstrip("/")
        assert shm.exists() and not gone(info["core"]) and not gone(info["recorder"])
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        wait_for(lambda: gone(info["core"]), what="core process gone")
        wait_for(lambda: gone(info["recorder"]), what="recorder process gone")
        wait_for(lambda: not shm.exists(), what="snapshot block unlinked")
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=30)
        for pid in (locals().get("info") or {}).values():
            if isinstance(pid, int) and not gone(pid):
                os.kill(pid, signal.SIGKILL)


class _DyingClock:
    """A device clock that fails once ``die`` is set: the tick thread dies."""

    def __init__(self) -> None:
        self.die = False
        self.t = 0.0

    def __call__(self) -> float:
        if self.die:
            raise RuntimeError("clock gone")
        self.t += 0.001
        return self.t


def test_restart_endpoint_needs_the_supervisor_and_brings_a_dead_core_back():
    from app.devices.fake_set import make_fake_devices

    clock = _DyingClock()
    core = Core(make_fake_devices(clock), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    rt = InProcessRuntime(core, clock=clock, realtime=False)
    try:
        with TestClient(create_app(token="sekrit", runtime=rt)) as c:
            clock.die = True
            wait_for(lambda: rt.snapshot().extra["core"]["alive"] is False, what="dead")
            status = c.get("/api/status").json()
            assert status["trial_state"] == "aborted" and status["estop"]
            assert status["faults"][0] == "core process died: RuntimeError: clock gone"
            assert status["core"]["alive"] is False and status["core"]["restarts"] == 0
            with pytest.raises(CoreUnavailable, match="clock gone"):
                rt.submit(EStop(who="t"))
            assert c.post("/api/core/restart").status_code == 401
            clock.die = False
            r = c.post("/api/core/restart", headers={"Authorization": "Bearer sekrit"})
            assert r.status_code == 200, r.text
            body = r.json()
            assert body["core"]["alive"] and body["core"]["restarts"] == 1
            s = rt.snapshot()
            assert s.estop and s.extra["core"]["alive"]
            rt.submit(Rearm(who="t"))
            wait_for(lambda: not rt.snapshot().estop, what="re-armed")
    finally:
        rt.close()


def test_process_ending_sees_a_killed_process_before_it_is_reaped():
    from app.runtime.core_health import process_ending

    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert not process_ending(p.pid)
        p.send_signal(signal.SIGKILL)
        wait_for(lambda: process_ending(p.pid), what="ending seen")
        assert p.poll() is not None or process_ending(p.pid)
    finally:
        p.kill()
        p.wait(timeout=30)
    assert not process_ending(p.pid) and not process_ending(None)
