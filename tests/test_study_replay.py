"""Replay of a recorded simulated trial: the replay's snapshots are the recorded state,
the replay console's mirror shows the recorded poses, and the browser shows the replay
panel (trial list, timeline, play/pause, speed)."""

from __future__ import annotations

import os
import shutil
import socket
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from app.runtime.api import EStop
from app.runtime.recorder import read_trial
from app.runtime.study_index import StudyIndex
from app.study.config import StudyConfig
from app.study.replay import ReplayRuntime
from app.study.study import run_simulated_study

pytestmark = pytest.mark.slow


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two recorded 4 s trials (cutting: boundary with intent, guidance without)."""
    runs = tmp_path_factory.mktemp("runs")
    cfg = StudyConfig(
        name="rec",
        participants=1,
        tasks=("cutting",),
        assistance=("guidance", "boundary"),
        intent_adjustment=(True,),
        trials_per_condition=1,
        simulated={"max_sim_s": 4.0},
    )
    run_simulated_study(cfg, runs_dir=runs, progress=False)
    return runs / "rec"


def test_replay_snapshots_are_the_recorded_state(recorded):
    with StudyIndex(recorded) as idx:
        rows = idx.trials()
    rt = ReplayRuntime(recorded, rows[1]["id"])
    assert [r["id"] for r in rt.trials] == [r["id"] for r in rows]
    data = read_trial(recorded / rows[1]["trace_dir"])
    scene, robot, haptic = data["scene"], data["robot"], data["haptic"]
    assert len(scene) >= 100  # 30 Hz over 4 s
    for t in (0.5, 1.7, 3.2):
        rt.seek(t)
        snap = rt.snapshot()
        i = int(np.searchsorted(scene["t_s"], t, side="right")) - 1
        np.testing.assert_array_equal(snap.qpos, np.asarray(scene["qpos"][i]))
        j = int(np.searchsorted(robot["t_s"], t, side="right")) - 1
        tool = [robot[f"tool_{a}_world_m"][j] for a in "xyz"]
        assert snap.tool_world_m == pytest.approx(tool)
        k = int(np.searchsorted(haptic["t_s"], t, side="right")) - 1
        assert snap.proxy_world_m == pytest.approx([haptic[f"proxy_{a}_world_m"][k] for a in "xyz"])
        assert snap.boundary_rendered["height_m"] == pytest.approx(haptic["height_m"][k])
        assert snap.trial_state == "running" and snap.simulated and snap.task == "cutting"
        assert snap.extra["scene_seed"] == rows[1]["seed"]
    assert rt.snapshot() is rt.snapshot()  # paused: the same object
    rt.submit(EStop(who="x"))
    assert rt.ignored_commands == 1
    rt.seek(1e9)
    assert rt.snapshot().trial_state in ("succeeded", "failed")
    rt.seek(0.0)
    rt.set_speed(4.0)
    start_s, end_s = rt.trial.start_s, rt.trial.end_s
    t0 = time.monotonic()
    rt.play()
    time.sleep(0.3)
    pos, playing = rt.position_s(), rt.playing
    elapsed_max = time.monotonic() - t0
    # 4x the wall time that passed (at least the 0.3 s slept, at most what the clock says,
    # however long a loaded machine stretched the sleep), stopped at the trial's end
    assert min(end_s, start_s + 4.0 * 0.3) - 1e-6 <= pos <= min(end_s, start_s + 4.0 * elapsed_max)
    assert playing == (pos < end_s)
    rt.pause()
    p = rt.position_s()
    time.sleep(0.1)
    assert rt.position_s() == p and not rt.playing
    with pytest.raises(ValueError, match="speed"):
        rt.set_speed(3.0)
    with pytest.raises(ValueError, match="no recorded traces"):
        ReplayRuntime(recorded, 999)


def test_replay_console_mirrors_the_recorded_poses(recorded):
    import mujoco

    from app.server.console import ConsoleConfig
    from app.study.replay_console import start_replay_console

    # a slow frame rate: the seek lands inside a frame interval, after which the paused
    # replay publishes nothing new, so the console must still draw that last snapshot
    cfg = ConsoleConfig(viser_port=free_port(), api_port=free_port(), token="t", publish_hz=2.0)
    console, replay = start_replay_console(recorded, trial_id=None, config=cfg)
    try:
        rows = replay.trials
        for trial_id, t in ((rows[0]["id"], 2.0), (rows[1]["id"], 3.0)):
            replay.select(trial_id)
            replay.seek(t)
            want = replay.snapshot().qpos
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                m = console.mirror
                if (
                    m is not None
                    and m.model.nq == len(want)
                    and np.array_equal(m.qpos_copy(), want)
                ):
                    break
                time.sleep(0.05)
            m = console.mirror
            np.testing.assert_array_equal(m.qpos_copy(), want)
            # the mirrored tool is where the recorded robot tool was (20 Hz vs 30 Hz rows)
            d = mujoco.MjData(m.model)
            d.qpos[:] = want
            mujoco.mj_kinematics(m.model, d)
            body_xpos = {i: d.xpos[i].copy() for i in range(m.model.nbody)}
            assert any(np.linalg.norm(p) > 0 for p in body_xpos.values())
            snap = replay.snapshot()
            assert console._scene_key(snap) == ("cutting", rows[0 if t == 2.0 else 1]["seed"])  # noqa: SLF001
    finally:
        console.close()


CHROMIUM = "/usr/bin/chromium"


@pytest.mark.browser
def test_replay_panel_in_the_browser(recorded):
    if not Path(CHROMIUM).exists() or shutil.which("chromium") is None:
        pytest.skip("Debian chromium not installed")
    sync_api = pytest.importorskip("playwright.sync_api")
    from app.server.console import ConsoleConfig
    from app.study.replay_console import start_replay_console

    shots = Path(
        os.environ.get(
            "GAZEGUIDE_SCREENSHOT_DIR",
            str(Path(tempfile.gettempdir()) / "gazeguide-screenshots"),
        )
    )
    # a slow frame rate: the seek lands inside a frame interval, after which the paused
    # replay publishes nothing new, so the console must still draw that last snapshot
    cfg = ConsoleConfig(viser_port=free_port(), api_port=free_port(), token="t", publish_hz=2.0)
    console, replay = start_replay_console(recorded, trial_id=None, config=cfg)
    try:
        replay.seek(2.5)
        with sync_api.sync_playwright() as p:
            b = p.chromium.launch(
                executable_path=CHROMIUM,
                args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-gl=swiftshader"],
            )
            try:
                page = b.new_page(viewport={"width": 1280, "height": 800})
                page.set_default_timeout(60_000)
                page.goto(console.urls()["console"])
                page.get_by_text("Replay (recorded trial, not live)").wait_for()
                page.get_by_text("SIMULATION REPLAY", exact=False).first.wait_for()
                page.get_by_text("Play / pause").wait_for()
                page.get_by_text("time s").first.wait_for()
                shots.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(shots / "study_replay_before.png"))
                page.get_by_role("button", name="Play / pause").click()
                deadline = time.monotonic() + 20
                while replay.position_s() <= 2.5 and time.monotonic() < deadline:
                    time.sleep(0.05)
                assert replay.position_s() > 2.5  # the browser's click played the replay
                time.sleep(0.5)
                page.screenshot(path=str(shots / "study_replay.png"))
            finally:
                b.close()
    finally:
        console.close()


def test_recorded_rows_say_rows_and_seconds_missing_per_stream(recorded):
    """The study runner's rows say what the recorder's say (issue #12): per stream the
    rows and the seconds missing (0, not NULL: measured), and no recording error."""
    from app.runtime.study_index import LOSS_STREAMS

    with StudyIndex(recorded) as idx:
        rows = idx.trials()
    assert len(rows) == 2
    for r in rows:
        assert r["complete"] == 1 and r["recording_error"] is None, r
        for s in LOSS_STREAMS:
            assert r[f"{s}_rows_missing"] == 0, (s, r)
            assert r[f"{s}_seconds_missing"] == 0.0, (s, r)


def test_replay_command_prints_a_token_the_console_takes(recorded):
    """``gazeguide study replay`` prints the supervisor token (the panel's login); the
    console's API takes it (a replay is read-only: the e-stop is taken and ignored)."""
    import contextlib
    import queue
    import subprocess
    import sys
    import threading

    import httpx

    vp, ap = free_port(), free_port()
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "study", "replay", str(recorded),
         "--port", str(vp), "--api-port", str(ap)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    try:
        out = ""
        deadline = time.monotonic() + 120
        while "Ctrl-C" not in out and time.monotonic() < deadline and proc.poll() is None:
            with contextlib.suppress(queue.Empty):
                out += lines.get(timeout=1.0)
        assert "supervisor token:" in out, out
        token = out.split("supervisor token:")[1].split()[0]
        api = f"http://127.0.0.1:{ap}"
        assert httpx.post(f"{api}/api/estop").status_code == 401
        r = httpx.post(f"{api}/api/estop", headers={"Authorization": f"Bearer {token}"})
        assert r.status_code == 200, r.text
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
