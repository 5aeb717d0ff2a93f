"""``gazeguide study supervise``: the runtime, the console and its study panel, built
together (the composition of a study run with people; it moves behind the system's
builders once those exist)."""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

from app.study.config import StudyConfig


def build_study_console(
    cfg: StudyConfig, runtime, *, runs_dir, simulated: bool, console_config, scene=None
):
    """A (not yet started) console over ``runtime`` with a study panel per browser;
    ``scene``: (task, seed) of the simulated scene the console mirrors, if any."""
    from app.server.console import Console
    from app.study.supervisor import StudyPanel, StudySession
    from app.system.runtime import scene_model

    session = StudySession(cfg, runtime, runs_dir=runs_dir, simulated=simulated)
    holder: dict = {}

    def is_supervisor(client_id: int) -> bool:
        panel = holder["console"].panels().get(client_id)
        return bool(getattr(panel, "supervisor", False))

    console = Console(
        runtime,
        config=console_config,
        owns_runtime=True,
        model_factory=scene_model,
        scene=scene,
        extra_panel=lambda client: StudyPanel(
            client, session, lambda: is_supervisor(client.client_id)
        ),
    )
    holder["console"] = console
    return console, session


def serve_study(
    cfg: StudyConfig,
    *,
    runs_dir: str | Path,
    task: str | None,
    console_config,
) -> int:
    from app.runtime.study_index import INDEX_FILE, StudyIndex, study_dir
    from app.study.protocol import schedule

    # the first trial still to run: from the study's index if it exists, else the plan
    folder = study_dir(runs_dir, cfg.name)
    todo = [(t.condition.task, t.seed) for t in schedule(cfg)]
    if (folder / INDEX_FILE).exists():
        with StudyIndex(folder) as idx:
            planned = idx.trials("position IS NOT NULL")
        if planned:
            todo = [(r["task"], r["seed"]) for r in planned if not r["complete"]]
    if not todo:
        print(f"study {cfg.name}: every trial is complete", file=sys.stderr)
        return 0
    task = task or todo[0][0]
    seed = next((sd for t, sd in todo if t == task), todo[0][1])
    print(f"starting the runtime ({task}) ...", flush=True)
    from app.study.execute import system_config
    from app.system.runtime import console_scene, start_runtime

    sys_cfg = system_config(cfg.system).with_overrides(
        [
            f"runtime.task={task}",
            f"sim.seed={seed}",
            f"runtime.study={cfg.name}",
            "runtime.recording.enabled=true",
            f"runtime.recording.dir={runs_dir}",
        ]
    )
    runtime = start_runtime(sys_cfg)
    simulated = bool(runtime.snapshot().simulated)
    try:
        console, _ = build_study_console(
            cfg,
            runtime,
            runs_dir=runs_dir,
            simulated=simulated,
            console_config=console_config,
            scene=console_scene(sys_cfg),
        )
    except Exception:
        runtime.close()
        raise
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *a: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        console.start()
        urls = console.urls()
        label = "SIMULATION " if simulated else ""
        print(f"gazeguide study supervise ({label}study {cfg.name}, {task})", flush=True)
        print(f"  console:          {urls['console']}", flush=True)
        print(f"  operator screen:  {urls['operator']}", flush=True)
        if "estop" in urls:
            print(f"  e-stop (POST):    {urls['estop']}", flush=True)
        print(f"  supervisor token: {console.token}", flush=True)
        print("  Ctrl-C to stop", flush=True)
        stop.wait()
    finally:
        console.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0
