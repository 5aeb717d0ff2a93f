"""Soak benchmark (SIMULATION): the demo runs for ``--minutes`` beside three headless
Chromium browsers on the console, an API fuzzer and an authenticated PUT flood, with
trials started and stopped all along, recorded.

What runs, all on this machine and loopback only:

- the demo as ``gazeguide demo --record`` builds it (the simulated system: MuJoCo world,
  simulated eye and operator; the core process, the recorder process; the console, viser
  and the HTTP API, in this process), logging to a file (``--log-file`` of the CLI);
- ``--browsers`` (3) headless Chromium (``/usr/bin/chromium`` through Playwright's
  ``executable_path``) on the console page, each its own process;
- an API fuzzer (one process, plain httpx): garbage requests (random methods and paths,
  random bytes, broken JSON, NaN/Infinity/huge numbers, wrong content types, odd
  Authorization headers), half with the token, at most ``--fuzz-rps`` a second;
- a PUT flood (one process): valid ``PUT /api/params`` with the token, as fast as the
  server answers (bounded by the run's end);
- an e-stop probe (one process, ``soak_lib/soak_estop.py``): every ``--estop-every-s``
  an e-stop with the token, timed to the first status with zero force, then a re-arm
  (``estop``: samples, p50/p99/max ms, timeouts); every other one goes to the e-stop
  station's own port instead (``estop_station``; its ``answer_*`` figures are until the
  station's answer, sent once the core acknowledged zero force);
- this process: a new trial every ``--trial-s`` (re-arm, start, stop), and /api/status
  polled every second.

Reports: ``crash`` (any of core, recorder, console gone, or status unreadable at the
end), the tracebacks, errors and warnings in the log (the warnings' kinds too), RSS (MB)
per process at the start of the measured window and at the end and its growth, the
recorder's dropped rows and every trial's missing rows from the study index, the
requests by status code.

Memory: RSS per process is sampled every ``--rss-every-s`` through the measured window
(``rss_series``: ``[t_s, MB]``); ``memory`` judges it (``soak_lib/soak_memory.py``):
growth in each half, the last half's slope in MB per 10 minutes, whether it levelled off, and
whether the console, core and recorder stay within ``--rss-bound-mb-per-10min`` (``memory.
bound_met``; None when the window is too short to tell). Chromium's own memory is
reported, not judged; ``console_heap_series`` gives the console's glibc heap
(``soak_lib/native_memory.py``: in use, freed but kept, arenas) and its threads at each
sample, to tell a step from a slope. The window leaves out start-up only (it
opens 30 s after every browser loaded its page: the first panels, viser's first scene
replay); every reload after that is in it, and the bound (3.0 MB per 10 minutes, 18 MB
an hour) is the same for every process. ``bench/console_memory.py`` probes what makes
the console grow.

    .venv/bin/python bench/soak.py --json --minutes 2
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import multiprocessing as mp
import os
import shutil
import socket
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent / "browser_lib"))  # chromium.py
sys.path.insert(0, str(Path(__file__).resolve().parent / "soak_lib"))
sys.path.insert(0, str(Path(__file__).resolve().parent / "estop_lib"))  # soak_estop's status read

import chromium  # noqa: E402 - bench/browser_lib/chromium.py
import soak_clients  # noqa: E402
from native_memory import malloc_stats  # noqa: E402
from soak_estop import estop_probe  # noqa: E402
from soak_memory import DEFAULT_BOUND_MB_PER_10MIN, memory_verdict  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

TOKEN = soak_clients.TOKEN


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def descendants(pid: int) -> list[int]:
    """``pid`` and every process below it (from /proc)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children.get(p, []))
    return out


def tree_rss_mb(pid: int) -> float:
    return round(sum(rss_mb(p) or 0.0 for p in descendants(pid)), 1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--browsers", type=int, default=3)
    ap.add_argument("--fuzz-rps", type=float, default=20.0)
    ap.add_argument("--trial-s", type=float, default=20.0)
    ap.add_argument("--rss-every-s", type=float, default=30.0, help="RSS sampling period")
    ap.add_argument(
        "--estop-every-s", type=float, default=15.0, help="e-stop probe period (0: none)"
    )
    ap.add_argument(
        "--estop-nice",
        type=int,
        default=0,
        help="the e-stop probe's nice (a supervisor's browser on another machine does not "
        "wait for this one's CPU: the console's -10 measures the console alone)",
    )
    ap.add_argument(
        "--estop-fifo",
        type=int,
        default=None,
        metavar="PRIORITY",
        help="run the e-stop probe at SCHED_FIFO PRIORITY instead (below the station's "
        "20: a real-time e-stop client; without it the probe's own wait for a CPU on the "
        "loaded machine is part of every figure)",
    )
    ap.add_argument(
        "--rss-bound-mb-per-10min",
        type=float,
        default=DEFAULT_BOUND_MB_PER_10MIN,
        help="the most RSS growth over the last half (console, core, recorder) that passes",
    )
    args = ap.parse_args()

    from app.config.logs import configure_logging
    from app.runtime.api import Rearm, StartTrial, StopTrial
    from app.runtime.study_index import LOSS_STREAMS, StudyIndex
    from app.server.console import ConsoleConfig
    from app.system.config import load_system_config
    from app.system.runtime import build_console, start_runtime

    work = Path(tempfile.mkdtemp(prefix="gazeguide-soak-"))
    log_file = work / "soak.log"
    configure_logging(file=log_file, process="console")  # the children append here too
    logging.getLogger("httpx").setLevel(logging.WARNING)  # the soak's own status polls
    runs = work / "runs"
    cfg = load_system_config(
        None, ["runtime.recording.enabled=true", f"runtime.recording.dir={runs}"]
    )
    result: dict = {"simulation": True, "label": "SIMULATION", "minutes": args.minutes}
    ctx = mp.get_context("spawn")
    stop, out, ready = ctx.Event(), ctx.Queue(), ctx.Queue()
    probing = ctx.Event()  # set while the probe's e-stop is out: no trial re-arm then
    procs: list = []
    handle = console = None
    status_fail = 0
    status_ok = 0
    trials_started = 0
    rss: dict = {}  # "start", "end": MB per process; "start_after_s"
    rss_series: dict[str, list] = {}  # process -> [[t_s since the window's start, MB]]
    console_heap: list[dict] = []  # the console's glibc heap at each RSS sample
    try:
        handle = start_runtime(cfg, trial_monitor=False)
        ccfg = ConsoleConfig(
            estop_port=0, viser_port=_free_port(), api_port=_free_port(), token=TOKEN
        )
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is the JSON's
            console = build_console(cfg, handle, ccfg, owns_runtime=False).start()
        port = console.api_port
        # cv2 (imported by the console) puts its folder on sys.path, which a spawned child
        # inherits: there cv2/typing would shadow the stdlib's typing
        saved = list(sys.path)
        sys.path[:] = [x for x in sys.path if not x.rstrip("/").endswith("cv2")]
        try:
            if os.path.exists(chromium.PATH):
                for i in range(args.browsers):
                    procs.append(
                        ctx.Process(
                            target=soak_clients.browser,
                            args=(console.viser_url, stop, out, ready),
                            name=f"browser{i}",
                        )
                    )
            else:
                result["browsers"] = f"not run: no {chromium.PATH}"
            procs.append(
                ctx.Process(
                    target=soak_clients.fuzz, args=(port, stop, out, args.fuzz_rps), name="fuzz"
                )
            )
            procs.append(
                ctx.Process(target=soak_clients.put_flood, args=(port, stop, out), name="put")
            )
            if args.estop_every_s > 0:
                procs.append(
                    ctx.Process(
                        target=estop_probe,
                        args=(port, TOKEN, stop, out, args.estop_every_s, args.estop_nice),
                        kwargs={
                            "station_port": console.station.port,
                            "fifo_priority": args.estop_fifo,
                            "probing": probing,
                        },
                        name="estop",
                    )
                )
            for p in procs:
                p.start()
        finally:
            sys.path[:] = saved
        joined = []
        end = time.monotonic() + 120.0
        n_browsers = sum(p.name.startswith("browser") for p in procs)
        while len(joined) < n_browsers and time.monotonic() < end:
            with contextlib.suppress(Exception):
                joined.append(ready.get(timeout=0.5))
        all_joined_at = time.monotonic() if len(joined) >= n_browsers else None

        import httpx

        def sample_rss() -> dict[str, float | None]:
            r = {
                "console_mb": rss_mb(os.getpid()),
                "core_mb": rss_mb(handle.core_pid),
                "recorder_mb": rss_mb(handle.recorder_pid) if handle.recorder_pid else None,
            }
            for p in procs:
                r[f"{p.name}_mb"] = tree_rss_mb(p.pid) if p.is_alive() else None
            return {k: None if v is None else round(v, 1) for k, v in r.items()}

        t_start = time.monotonic()
        t_end = t_start + 60.0 * args.minutes
        next_trial = t_start
        warm_sampled = False
        t_window = next_rss = None

        def add_rss_sample(now: float) -> None:
            for k, v in sample_rss().items():
                rss_series.setdefault(k, []).append([round(now - t_window, 1), v])
            # where a console step comes from: glibc's heap and the thread count
            heap = {k: v for k, v in (malloc_stats() or {}).items() if k != "arena_sizes_mb"}
            threads = len(os.listdir("/proc/self/task"))  # native threads too
            console_heap.append({"t_s": round(now - t_window, 1), **heap, "threads": threads})

        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as c:
            while time.monotonic() < t_end:
                now = time.monotonic()
                while all_joined_at is None and not ready.empty():  # a browser that was slow
                    with contextlib.suppress(Exception):
                        joined.append(ready.get_nowait())
                    if len(joined) >= n_browsers:
                        all_joined_at = now
                # the measured window starts 30 s after every browser loaded its page (or,
                # if one never does, a fifth into the run): start-up is not growth
                settled = all_joined_at is not None and now - all_joined_at >= 30.0
                late = now - t_start >= 0.2 * 60 * args.minutes
                if not warm_sampled and (settled or (all_joined_at is None and late)):
                    rss["start"] = sample_rss()
                    rss["start_after_s"] = round(now - t_start, 1)
                    warm_sampled = True
                    t_window, next_rss = now, now
                if next_rss is not None and now >= next_rss:
                    add_rss_sample(now)
                    next_rss += args.rss_every_s
                # not while the probe's e-stop is out: its re-arm would lift the e-stop
                # before the probe saw zero force (a sample lost as a timeout)
                if now >= next_trial and not probing.is_set():
                    if trials_started:
                        handle.submit(StopTrial(who="soak"))
                    handle.submit(Rearm(who="soak"))  # the fuzzer may have e-stopped it
                    handle.submit(StartTrial(who="soak"))
                    trials_started += 1
                    next_trial = now + args.trial_s
                try:
                    c.get("/api/status").json()["recorder"]
                    status_ok += 1
                except (httpx.HTTPError, ValueError, KeyError, TypeError):
                    status_fail += 1
                time.sleep(1.0)
        handle.submit(StopTrial(who="soak"))
        rss["end"] = sample_rss()
        if t_window is not None:
            add_rss_sample(time.monotonic())
        result["browsers_joined"] = joined
        snap = handle.snapshot()
        result["core_alive"] = handle.core_alive
        result["recorder"] = snap.extra.get("recorder")
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as c:
            try:
                c.get("/api/status").raise_for_status()
                result["status_readable_at_end"] = True
            except httpx.HTTPError:
                result["status_readable_at_end"] = False
        stop.set()
        clients = soak_clients.collect_reports(out, len(procs))
        result["clients"] = [c for c in clients if "estop" not in c]
        probe = next((c for c in clients if "estop" in c), {})
        result["estop"] = probe.get("estop")
        result["estop_station"] = probe.get("estop_station")
    finally:
        soak_clients.stop_processes(procs, stop)
        if console is not None:
            # viser prints "Server stopped" on close: stdout is the JSON's
            with contextlib.suppress(Exception), contextlib.redirect_stdout(sys.stderr):
                console.close()
        if handle is not None:
            time.sleep(0.5)
            handle.close()
    with StudyIndex(runs / cfg.runtime.study) as idx:
        rows = idx.trials()
    result["trials"] = len(rows)
    result["trials_complete"] = sum(r["complete"] for r in rows)
    result["recording_rows_missing"] = {
        s: sum(r[f"{s}_rows_missing"] or 0 for r in rows) for s in LOSS_STREAMS
    }
    result["recording_dropped_rows"] = (result.get("recorder") or {}).get("dropped_rows")
    text = log_file.read_text(errors="replace") if log_file.exists() else ""
    result["log_tracebacks"] = text.count("Traceback (most recent call last)")
    result["log_errors"] = sum(1 for line in text.splitlines() if "ERROR" in line)
    warnings = [line for line in text.splitlines() if " WARNING]" in line or "Warning:" in line]
    result["log_warnings"] = len(warnings)
    # each kind once (the logger and the message's start), to see what to mend
    kinds = Counter(w.split("] ", 1)[-1][:90] for w in warnings)
    result["log_warning_kinds"] = dict(kinds.most_common(12))
    result["log_lines"] = len(text.splitlines())
    result["status_polls_ok"], result["status_polls_failed"] = status_ok, status_fail
    result["rss"] = rss
    if "start" in rss and "end" in rss:
        result["rss_growth_mb"] = {
            k: None if rss["start"][k] is None or rss["end"].get(k) is None
            else round(rss["end"][k] - rss["start"][k], 1)
            for k in rss["start"]
            if k.endswith("_mb")
        }  # fmt: skip
    result["crash"] = not (
        result.get("core_alive")
        and (result.get("recorder") or {}).get("alive")
        and result.get("status_readable_at_end")
    )
    result["rss_series"] = rss_series
    result["console_heap_series"] = console_heap
    result["memory"] = memory_verdict(
        rss_series,
        judged=("console_mb", "core_mb", "recorder_mb"),
        bound_mb_per_10min=args.rss_bound_mb_per_10min,
    )
    result["load_1min_at_end"] = round(os.getloadavg()[0], 2)
    result["log_file"] = str(log_file) if os.environ.get("SOAK_KEEP") else None
    if not os.environ.get("SOAK_KEEP"):
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
